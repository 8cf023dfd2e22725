name: hover
description: Hover at (0, 0, 1 m) from the trim of one allocation.
duration_s: 30.0
initial_position_m: [0.0, 0.0, 1.0]
initial_euler_deg: [0.0, 0.0, 0.0]
settling_tolerance_m: 0.05
trajectory:
  _target_: slcli.scenario.trajectory.PoseTrajectory
  start: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
  moves: []
disturbance:
  _target_: slcli.scenario.disturbance.NoDisturbance
