# Report §3's "directly the desired forces": an MPC whose decision variables are the cable forces
# over the horizon, with the allocation's rows (separation of the predicted quadrotor positions,
# no crossing, taut cables, force limit, cone) at every step (slcli.control.mpc_forces). It
# replaces load controller + allocation: the load_controller group is not used. Team rebuilds
# after a fault and terrain clearance rows are not supported (refused before the run).
_target_: slcli.control.mpc_forces.MpcForceController
horizon_steps: 40            # N: 2 s at T_opt = 0.05 s
step_s: ${sim.allocation_period_s}   # the horizon step is the allocation period
state_weights: [100, 100, 100, 400, 400, 400, 4, 4, 4, 4, 4, 4]   # Table 4, as the LQR
input_weights: [400, 400, 400, 625, 625, 625]
integral_weights: [10.0, 10.0, 10.0]
design_model: physical       # physical (-A_l/m_l, the plant's sign) | report (+A_l/m_l as printed)
terminal_cost: lqr           # lqr: discrete Riccati P | stage: Q
integral_limit_ms: 40.0      # anti-windup |int e_p| [m s]
max_qp_iterations: 100
nullspace_weight: 1.0        # eq. 22's |c|^2 per step
elastic_penalty: 1000.0      # price of a step's constraint violation (infeasible: RELAXED)
trust_region_N: 1.0
iterations_per_period: 1     # real-time iteration: one QP per period on the shifted plan
initial_iterations: 10
step_tolerance_N: 1.0e-6
# the first move's wrench split again by eq. 22 on the exact rows (warm-started at the plan):
# without it one QP's linearisation error of the separation rows builds up (on §5.3, 850 of
# 1400 periods beyond a row, by up to 0.5)
exact_first_step: true
constraints:                 # the limits of allocation=nullspace_qp (and its first solve)
  _target_: slcli.control.allocation.NullspaceQpAllocator
  safety_distance_m: 1.45
  min_tension_N: 0.2
  max_force_N: 6.0
  cone_half_angle_deg: 45.0
  cone_faces: 8
  model_offsets: true
