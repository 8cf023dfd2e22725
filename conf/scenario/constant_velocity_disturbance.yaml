name: constant_velocity_disturbance
description: "Report §5.3: from t=1 s accelerate to 2 m/s along x in 6 s; at t=35 s a (0, 2, -1) N step smoothed by eq. 38."
duration_s: 70.0
initial_position_m: [0.0, 0.0, 1.0]
initial_euler_deg: [0.0, 0.0, 0.0]
settling_tolerance_m: 0.05
trajectory:
  _target_: slcli.scenario.trajectory.PoseTrajectory
  start: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
  moves:
    - {kind: velocity, start_time_s: 1.0, duration_s: 6.0, target: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]}
disturbance:
  _target_: slcli.scenario.disturbance.FilteredStep
  start_time_s: 35.0
  force_N: [0.0, 2.0, -1.0]
  moment_Nm: [0.0, 0.0, 0.0]
  natural_frequency_radps: 15.0
  damping_ratio: 0.7
