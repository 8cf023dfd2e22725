# The LQR of lqr_tuned with a disturbance observer (slcli.control.wind_rejection, docs/wind.md
# §5): the external force on the whole team, estimated once per allocation period from its
# momentum, split between the bodies by the drag model (one wind), rejected in the load wrench
# and in eq. 23.
defaults:
  - lqr_tuned
  - _self_
_target_: slcli.control.wind_rejection.DisturbanceRejectingLqr
observer_time_constant_s: 0.2   # tau of the first-order observer [s]
reject_load: true               # F_CG - A_l w_hat
reject_quadrotors: true         # eq. 23 receives F_i - A w_hat
