# @package _global_
# The tuned LQR weights (load_controller=lqr_tuned) and the eq. 22 allocation.
# A control stack by one name, for sweeps over designs:  slcli run design=lqr_tuned ...
defaults:
  - override /load_controller: lqr_tuned
  - override /allocation: nullspace_qp
