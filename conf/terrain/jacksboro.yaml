# A real elevation model that ships with matplotlib (its sample data, no download): the USGS
# 3-arc-second grid over the Jacksboro fault, Tennessee (344 x 403 cells of 74 m x 93 m,
# 236-1076 m; lon -84.414..-84.078, lat 36.446..36.733). Needs rasterio: pip install 'slcli[dem]'.
# Local east-north metres about `origin` (lon, lat [deg]; null: the grid's centre).
#   slcli run scenario=terrain_following_real
surface:
  _target_: slcli.scenario.terrain.dem.JacksboroTerrain
  origin: null        # [lon, lat] of the local frame's origin (WGS84 degrees); null: the raster's centre
  origin_crs: lonlat  # lonlat | raster: origin in the raster's own CRS units (easting, northing)
  margin_m: 100.0
  max_fill_m: 100.0
  height_scale: 1.0
  height_offset_m: 0.0
quad_margin_m: 1.0
load_margin_m: 0.3
