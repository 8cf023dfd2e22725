# Reference: the same eq. 22 problem with exact constraints, scipy SLSQP (slow; for checks).
_target_: slcli.control.allocation.SlsqpAllocator
safety_distance_m: 1.45
min_tension_N: 0.2
max_force_N: 6.0
cone_half_angle_deg: 45.0
cone_faces: 8
initial_splay_deg: 15.0
initial_starts: 4        # first solve: splayed guess + seeded perturbations, best kept
seed: 0
model_offsets: true       # predict P_i and trim with the cable offsets | false: as at the c.g. (report)
