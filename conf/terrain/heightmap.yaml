# A height grid from a file (.npy or .csv; rows along y), bicubic spline interpolation.
# heights[j][i] is at (origin_m[0] + i * spacing_m[0], origin_m[1] + j * spacing_m[1]).
# Relative paths are tried from the working directory, then from this config tree.
#   slcli run scenario=terrain_following terrain=heightmap
surface:
  _target_: slcli.scenario.terrain.surfaces.HeightMapTerrain
  path: terrain/maps/valley.csv
  origin_m: [-12.0, -20.0]
  spacing_m: [4.0, 4.0]
  height_offset_m: 0.0
  height_scale: 1.0
quad_margin_m: 1.0
load_margin_m: 0.3
