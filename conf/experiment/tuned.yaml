# @package _global_
# The report's design with the tuned LQR (load_controller=lqr_tuned) as an overlay, to name it
# beside the others in a sweep over designs (+sweep=wind_envelope).
defaults:
  - override /load_controller: lqr_tuned
