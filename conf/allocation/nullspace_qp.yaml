# Report §3.2, eq. 21-22: null-space term by sequential QPs (PIQP), re-solved every T_opt.
_target_: slcli.control.allocation.NullspaceQpAllocator
safety_distance_m: 1.45   # d_s = 1 m + 2 L (Table 3)
min_tension_N: 0.2        # taut-cable margin (not given in the report)
max_force_N: 6.0          # per cable (not given; ~11.9 N thrust minus 4.6 N own weight, margin)
cone_half_angle_deg: 45.0 # cable direction region about the load z axis (not given)
cone_faces: 8
initial_splay_deg: 15.0
initial_starts: 4        # first solve: splayed guess + seeded perturbations, best kept
seed: 0
trust_region_N: 1.0
iterations_per_period: 10   # SQP iterations per T_opt (stops early once converged, like fmincon)
initial_iterations: 100
step_tolerance_N: 1.0e-7
elastic: true             # infeasible linearisation: take the least-violating step (RELAXED)
elastic_penalty: 100.0
accept_feasible_step: true  # a small step that lands feasible ends the period's iterations
accept_step_N: 0.01
move_weight: 0.0          # |c - c_prev|^2 weight (move suppression) | 0: eq. 22's |c|^2 alone
solver: active_set        # each QP first on the last binding rows (compiled), PIQP on a miss | piqp: PIQP always
model_offsets: true       # predict P_i and trim with the cable offsets | false: as at the c.g. (report)
