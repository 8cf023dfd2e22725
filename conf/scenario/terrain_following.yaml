# @package _global_
# Carry the load at a constant height above rolling hills. From t=1 s the load
# accelerates to 2 m/s along +x in 6 s (eq. 35), z_des = h(x, y) + height_agl_m with the
# matching velocity and acceleration feed-forward; 70 s (~130 m). The terrain is a config group:
#   slcli run scenario=terrain_following                     # rolling hills
#   slcli run scenario=terrain_following terrain=flat        # the same transport over flat ground
#   slcli run scenario=terrain_following scenario.trajectory.lookahead.enabled=true
defaults:
  - override /terrain: rolling_hills
  - _self_
scenario:
  name: terrain_following
  description: "3 quadrotors carry the load at 3 m above rolling hills at 2 m/s."
  duration_s: 70.0
  # null: the reference start, (x0, y0, terrain(x0, y0) + height_agl_m), over any terrain.
  initial_position_m: null
  initial_euler_deg: [0.0, 0.0, 0.0]
  settling_tolerance_m: 0.05
  trajectory:
    _target_: slcli.scenario.terrain.following.TerrainFollowingTrajectory
    terrain: ${terrain.surface}
    height_agl_m: 3.0
    start: [0.0, 0.0, 0.0, 0.0, 0.0]  # x, y [m], roll, pitch, yaw [deg]
    speed_mps: 2.0
    heading_deg: 0.0
    speed_start_s: 1.0
    speed_ramp_s: 6.0
    moves: []  # more eq. 35 moves (PoseTrajectory format, z entry null), e.g. waypoints
    lookahead:
      enabled: false
      lookahead_s: 3.0
      smoothing_s: 1.5
      grid_dt_s: 0.01
  disturbance:
    _target_: slcli.scenario.disturbance.NoDisturbance
