# @package _global_
# Tracking error of the §5.3 scenario vs the size and horizontal direction of the step force.
#   slcli run +sweep=disturbances
defaults:
  - override /scenario: constant_velocity_disturbance
params:
  disturbance_N: 2.0
  disturbance_azimuth_deg: 90.0
scenario:
  duration_s: 60.0
  disturbance:
    force_N:
      - "${mul:${params.disturbance_N},${cos_deg:${params.disturbance_azimuth_deg}}}"
      - "${mul:${params.disturbance_N},${sin_deg:${params.disturbance_azimuth_deg}}}"
      - -0.5
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      params.disturbance_N: 0.5,1.0,1.5,2.0
      params.disturbance_azimuth_deg: 0,90
sweep_plots:
  - name: error_vs_disturbance
    x: params.disturbance_N
    metric: pos_err_max_m
    group: params.disturbance_azimuth_deg
    title: "Max position error vs disturbance force"
