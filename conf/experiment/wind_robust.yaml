# @package _global_
# A design that flies in a wind it is not told about (docs/wind.md §5): the controllers only,
# never the wind.   slcli run +experiment=wind_robust wind=constant 'wind.mean_mps=[6,0,0]'
defaults:
  - override /load_controller: lqr_observer
allocation:
  # the separation rows hold d_s + 0.15 m between the predicted quadrotor positions: in a wind's
  # transients the quadrotors lag them by 0.05-0.15 m (docs/wind.md §5)
  separation_margin_m: 0.15
