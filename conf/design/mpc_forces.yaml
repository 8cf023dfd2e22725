# @package _global_
# The cable-force MPC (allocation=mpc_forces): load controller and allocation in one; the load_controller group is not used.
# A control stack by one name, for sweeps over designs:  slcli run design=mpc_forces ...
defaults:
  - override /load_controller: lqr
  - override /allocation: mpc_forces
