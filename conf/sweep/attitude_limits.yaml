# @package _global_
# Where does the allocation stop finding feasible cable forces? Final roll x pitch of a 20-s
# attitude maneuver at constant position (report §5.4: ~30 deg on one axis, ~20 deg on both).
#   slcli run +sweep=attitude_limits
params:
  final_roll_deg: 0.0
  final_pitch_deg: 0.0
scenario:
  name: attitude_limits
  description: Attitude maneuver to (roll, pitch) at constant position.
  duration_s: 40.0
  trajectory:
    moves:
      - kind: position
        start_time_s: 0.0
        duration_s: 20.0
        target: [0.0, 0.0, 1.0, "${params.final_roll_deg}", "${params.final_pitch_deg}", 0.0]
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      params.final_roll_deg: 0,10,20,30,40
      params.final_pitch_deg: 0,10,20,30,40
sweep_plots:
  - name: feasibility_map
    x: params.final_roll_deg
    y: params.final_pitch_deg
    metric: att_err_max_deg
    title: "Attitude limits: max attitude error [deg], non-ok runs marked"
