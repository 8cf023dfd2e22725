# @package _global_
# Terrain following over the real DEM: AGL error and clearances vs transport speed,
# with and without look-ahead, over the same 400 m of the Jacksboro fault DEM (the duration
# follows the speed: 4 s + 400 m / speed).
#   slcli run +sweep=terrain_real
defaults:
  - override /scenario: terrain_following_real
params:
  speed_mps: 2.0
  lookahead: false
scenario:
  trajectory:
    lookahead:
      enabled: ${params.lookahead}
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      params.speed_mps: 1.0,2.0,3.0,4.0
      params.lookahead: false,true
sweep_plots:
  - name: agl_error_rms
    x: params.speed_mps
    metric: agl_err_rms_m
    group: params.lookahead
    title: "Terrain following over the Jacksboro DEM: AGL error RMS [m] vs speed"
  - name: agl_error_max
    x: params.speed_mps
    metric: agl_err_max_m
    group: params.lookahead
    title: "Terrain following over the Jacksboro DEM: max AGL error [m] vs speed"
  - name: clearance_min_quad
    x: params.speed_mps
    metric: clearance_min_quad_m
    group: params.lookahead
    title: "Terrain following over the Jacksboro DEM: lowest quadrotor clearance [m]"
