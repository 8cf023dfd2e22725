# @package _global_
# Separation violation of the §5.2 maneuver vs the size and direction of the cable offset on
# every quadrotor (the same body-frame offset on all three).
#   slcli run +sweep=attachment_offsets
params:
  offset_m: 0.05
  offset_azimuth_deg: 0.0
  offset_z_m: -0.03
scenario:
  name: attachment_offsets
plant:
  team:
    quad_attachment_m:
      - ["${mul:${params.offset_m},${cos_deg:${params.offset_azimuth_deg}}}", "${mul:${params.offset_m},${sin_deg:${params.offset_azimuth_deg}}}", "${params.offset_z_m}"]
      - ["${mul:${params.offset_m},${cos_deg:${params.offset_azimuth_deg}}}", "${mul:${params.offset_m},${sin_deg:${params.offset_azimuth_deg}}}", "${params.offset_z_m}"]
      - ["${mul:${params.offset_m},${cos_deg:${params.offset_azimuth_deg}}}", "${mul:${params.offset_m},${sin_deg:${params.offset_azimuth_deg}}}", "${params.offset_z_m}"]
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      params.offset_m: 0.0,0.02,0.04,0.06,0.08
      params.offset_azimuth_deg: 0,90,180,270
sweep_plots:
  - name: violation_vs_offset
    x: params.offset_m
    metric: separation_violation_max_pct
    group: params.offset_azimuth_deg
    title: "Separation violation vs cable offset on the quadrotors"
