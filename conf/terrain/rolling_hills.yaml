# Rolling hills along +x (the terrain_following scenario): flat around the start, then Gaussian
# hills of 1.5-3 m and a gentle cross-track wave. Heights in metres, positions in world x, y.
surface:
  _target_: slcli.scenario.terrain.surfaces.AnalyticTerrain
  base_height_m: 0.0
  hills:
    - {center_m: [25.0, 0.0], height_m: 2.0, width_m: [6.0, 12.0]}
    - {center_m: [42.0, 3.0], height_m: 3.0, width_m: [7.0, 10.0], angle_deg: 20.0}
    - {center_m: [60.0, -4.0], height_m: -1.5, width_m: [6.0, 9.0]}
    - {center_m: [78.0, 1.0], height_m: 2.5, width_m: [5.0, 8.0]}
    - {center_m: [98.0, -2.0], height_m: 1.5, width_m: [8.0, 8.0]}
  ramps:
    - {rise_m: 1.0, start_m: 104.0, length_m: 16.0, direction_deg: 0.0}
  waves:
    - {amplitude_m: 0.3, wavelength_m: 25.0, direction_deg: 90.0, phase_deg: 0.0}
quad_margin_m: 1.0
load_margin_m: 0.3
