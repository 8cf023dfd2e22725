# @package _global_
# Report §3: the report's LQR (eq. 12-16, Table 4) and the eq. 22 allocation.
# A control stack by one name, for sweeps over designs:  slcli run design=lqr ...
defaults:
  - override /load_controller: lqr
  - override /allocation: nullspace_qp
