# @package _global_
# The terrain-following transport over real ground, the Jacksboro fault DEM
# (terrain=jacksboro): from a point on a ridge's flank (-84.27834 E, 36.57974 N, 903 m) the
# team flies 400 m SSE (heading -66.64 deg from east) over a crest (952 m) and down to 888 m,
# the load 3 m above the ground, at 2 m/s (slopes along the path up to 0.41, across it 0.11).
# The start is given in lon/lat (frame: lonlat) and is also the local frame's origin, so the
# run starts at x = y = 0 and z = the ground + 3 m (initial_position_m: null = the reference's
# start).
#   slcli run scenario=terrain_following_real
#   slcli run scenario=terrain_following_real scenario.trajectory.lookahead.enabled=true
#   slcli run +sweep=terrain_real        # speed x look-ahead over the same 400 m
defaults:
  - override /terrain: jacksboro
  - _self_
params:
  route_m: 400.0
  speed_mps: 2.0
terrain:
  surface:
    origin: [-84.27834, 36.57974]
scenario:
  name: terrain_following_real
  description: "3 quadrotors carry the load 3 m above a real DEM (Jacksboro fault) at 2 m/s."
  # the speed ramp (from 1 s, over 6 s) costs 4 s: route_m is flown by 4 s + route_m / speed
  duration_s: "${add:4.0,${div:${params.route_m},${params.speed_mps}}}"
  initial_position_m: null
  initial_euler_deg: [0.0, 0.0, 0.0]
  settling_tolerance_m: 0.05
  trajectory:
    _target_: slcli.scenario.terrain.following.TerrainFollowingTrajectory
    terrain: ${terrain.surface}
    frame: lonlat
    height_agl_m: 3.0
    start: [-84.27834, 36.57974, 0.0, 0.0, 0.0]  # lon, lat [deg], roll, pitch, yaw [deg]
    speed_mps: ${params.speed_mps}
    heading_deg: -66.64
    speed_start_s: 1.0
    speed_ramp_s: 6.0
    moves: []
    lookahead:
      enabled: false
      lookahead_s: 3.0
      smoothing_s: 1.5
      grid_dt_s: 0.01
  disturbance:
    _target_: slcli.scenario.disturbance.NoDisturbance
