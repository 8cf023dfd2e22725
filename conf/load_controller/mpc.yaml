# Report §3's alternative: linear MPC of the load wrench on the eq. 12 model with the position
# integral, warm-started sparse PIQP each period over the reference preview, the wrench bounds
# the allocation's cable limits allow (slcli.control.mpc). Weights: Table 4, as the LQR.
_target_: slcli.control.mpc.MpcLoadController
horizon_steps: 40            # N: 2 s at T_opt = 0.05 s
step_s: ${sim.allocation_period_s}   # the horizon step is the allocation period
state_weights: [100, 100, 100, 400, 400, 400, 4, 4, 4, 4, 4, 4]
input_weights: [400, 400, 400, 625, 625, 625]
integral_weights: [10.0, 10.0, 10.0]
design_model: physical       # physical (-A_l/m_l, the plant's sign) | report (+A_l/m_l as printed)
terminal_cost: lqr           # lqr: discrete Riccati P (the first move is the LQR law off the bounds) | stage: Q
integral_limit_ms: 40.0      # anti-windup |int e_p| [m s]
max_qp_iterations: 100
# polytope: the exact least-norm rows. box: the largest box inside them, cheaper, but it allows
# only +-0.55 N of lateral force at Table 3's geometry, less than §5.3's 2 N step (the load drifts
# off and the run diverges). none: unbounded.
wrench_bounds: polytope
# the allocation's cable limits (the defaults of allocation=nullspace_qp when it has none)
min_tension_N: ${oc.select:allocation.min_tension_N,0.2}
max_force_N: ${oc.select:allocation.max_force_N,6.0}
cone_half_angle_deg: ${oc.select:allocation.cone_half_angle_deg,45.0}
cone_faces: ${oc.select:allocation.cone_faces,8}
