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
# attitude governor: the reference leans towards F_CG, by at most lean_max_deg, when F_CG is
# more than lean_limit_deg - lean_margin x (RMS attitude error) off its z axis, so that gusts do
# not push the cables out of the allocation's cone (docs/wind.md §5); lean_limit_deg: 90: off
lean_limit_deg: 35.0            # beta_0 [deg]: no lean in a steady 6 m/s wind (33 deg there)
lean_margin: 2.0                # kappa: degrees of limit per degree of RMS attitude error
lean_spread_time_constant_s: 3.0  # the RMS's exponential window [s]
lean_max_deg: 20.0              # the largest lean [deg]: a load aligned with every gust swings
