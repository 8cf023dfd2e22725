# @package _global_
# AGL error of the terrain_following scenario vs transport speed and hill height.
# The terrain is periodic rolling hills along the path (a sinusoid of wavelength 40 m, crest to
# trough = hill_height_m, plus a cross-track wave), so every speed sees the same ground shape per
# metre; at 60 s even the slowest job crosses a full hill. The heat maps mark non-ok jobs.
#   slcli run +sweep=terrain
defaults:
  - override /scenario: terrain_following
params:
  speed_mps: 2.0
  hill_height_m: 2.0
scenario:
  duration_s: 60.0
  trajectory:
    speed_mps: ${params.speed_mps}
terrain:
  surface:
    _target_: slcli.scenario.terrain.surfaces.AnalyticTerrain
    base_height_m: 0.0
    hills: []
    ramps: []
    waves:
      - {amplitude_m: "${mul:0.5,${params.hill_height_m}}", wavelength_m: 40.0, direction_deg: 0.0, phase_deg: 0.0}
      - {amplitude_m: 0.3, wavelength_m: 25.0, direction_deg: 90.0, phase_deg: 0.0}
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      params.speed_mps: 1.0,2.0,3.0,4.0
      params.hill_height_m: 0.0,1.0,2.0,3.0,4.0
sweep_plots:
  - name: agl_error_rms
    x: params.speed_mps
    y: params.hill_height_m
    metric: agl_err_rms_m
    title: "Terrain following: AGL error RMS [m] vs speed and hill height"
  - name: agl_error_max
    x: params.speed_mps
    y: params.hill_height_m
    metric: agl_err_max_m
    title: "Terrain following: max AGL error [m] vs speed and hill height"
  - name: clearance_min_quad
    x: params.speed_mps
    y: params.hill_height_m
    metric: clearance_min_quad_m
    title: "Terrain following: lowest quadrotor clearance [m]"
