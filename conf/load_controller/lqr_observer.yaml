# The LQR of lqr_tuned with disturbance observers (slcli.control.wind_rejection, docs/wind.md
# §5): the external force on the whole team, estimated once per allocation period from its
# momentum, split between the bodies by the drag model (one wind), rejected in the load wrench
# and in eq. 23; the external moment on the load, rejected in the wrench; and a spring-damper
# across each cable that holds each quadrotor at its predicted position (eq. 22).
# The observers' time constants and the spring: trial 20 of the 24-trial robust tuning study
# (slcli run +sweep=tune_robust, docs/wind.md §5), validated on studies of another seed.
defaults:
  - lqr_tuned
  - _self_
_target_: slcli.control.wind_rejection.DisturbanceRejectingLqr
observer_time_constant_s: 0.135  # tau of the first-order observer [s]
moment_observer_time_constant_s: 0.398  # tau of the load-moment observer [s]
reject_load: true               # F_CG - A_l w_hat
reject_load_moment: true        # M - tau_hat: the load's external moment (body frame)
reject_quadrotors: true         # eq. 23 receives F_i - A w_hat
cable_direction_gain_Npm: 1.75  # K of K (P_i - p_i) across the cable [N/m]; 0: off
cable_direction_damping_Nspm: 1.37  # D of D (v_attach - v_i) across the cable [N s/m]
