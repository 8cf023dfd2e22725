# @package _global_
# The wrench MPC (load_controller=mpc) and the eq. 22 allocation.
# A control stack by one name, for sweeps over designs:  slcli run design=mpc ...
defaults:
  - override /load_controller: mpc
  - override /allocation: nullspace_qp
