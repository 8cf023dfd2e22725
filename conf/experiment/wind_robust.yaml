# @package _global_
# A design that flies in a wind it is not told about (docs/wind.md): the controllers only, never
# the wind.   slcli run +experiment=wind_robust wind=constant 'wind.mean_mps=[6,0,0]'
defaults:
  - override /load_controller: lqr_observer
