# @package _global_
# A design that flies in a wind it is not told about (docs/wind.md §5): the controllers only,
# never the wind.   slcli run +experiment=wind_robust wind=constant 'wind.mean_mps=[6,0,0]'
defaults:
  - override /load_controller: lqr_observer
allocation:
  # the separation rows hold d_s + 0.15 m between the predicted quadrotor positions: in a wind's
  # transients the quadrotors lag them by 0.05-0.15 m (docs/wind.md §5)
  separation_margin_m: 0.15
  # move suppression: the internal forces follow their optimum over ~40 periods (2 s) instead
  # of jumping between the local optima of eq. 22, which a quadrotor 3 m out on its cable
  # cannot follow (docs/wind.md §5; the weight from the robust tuning study)
  move_weight: 38.1
