name: nominal
description: "Report §5.1: (0,0,1 m) -> (5,3,8 m), (10, -10, 70) deg in 20 s, no disturbance."
duration_s: 60.0
initial_position_m: [0.0, 0.0, 1.0]
initial_euler_deg: [0.0, 0.0, 0.0]
settling_tolerance_m: 0.05
trajectory:
  _target_: slcli.scenario.trajectory.PoseTrajectory
  start: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
  moves:
    - {kind: position, start_time_s: 0.0, duration_s: 20.0, target: [5.0, 3.0, 8.0, 10.0, -10.0, 70.0]}
disturbance:
  _target_: slcli.scenario.disturbance.NoDisturbance
