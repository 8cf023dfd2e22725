# The LQR of lqr_tuned with a disturbance observer (slcli.control.wind_rejection, docs/wind.md):
# the external force and moment on the load and the external force on each quadrotor, estimated
# once per allocation period from the state, rejected in the load wrench and in eq. 23.
defaults:
  - lqr_tuned
  - _self_
_target_: slcli.control.wind_rejection.DisturbanceRejectingLqr
observer_time_constant_s: 0.2   # tau of the first-order observer [s]
reject_load: true               # F_CG - d_l, M - tau_l
reject_quadrotors: true         # eq. 23 receives F_i - d_i
