# A GeoTIFF elevation model (SRTM, Copernicus DEM, national lidar grids) in any CRS, read with
# rasterio (pip install 'slcli[dem]'). Only the cells under the flight plus margin_m are read.
# Geographic rasters (lon/lat) fly in local east-north metres about `origin`; projected ones
# (UTM...) in their own metres minus `origin`. `origin` is lon, lat [deg] whatever the raster's
# CRS (origin_crs: raster reads it in the raster's own units); null: the raster's centre.
# Nodata cells take the nearest valid cell's height; a flight over a hole farther than
# max_fill_m from valid data is refused. Relative paths: this config tree, then
# the working directory. The default is a small cut of the Jacksboro DEM that ships here
# (36 rows x 34 columns of 3 arc-seconds around the terrain_following_real route, EPSG:4326).
#   slcli run scenario=terrain_following_real terrain=geotiff        # the same flight, from a file
#   slcli run scenario=terrain_following_real terrain=geotiff terrain.surface.path=tile.tif \
#     terrain.surface.origin=[7.6586,45.9763] scenario.trajectory.start=[7.6586,45.9763,0,0,0]
surface:
  _target_: slcli.scenario.terrain.dem.GeoTiffTerrain
  path: terrain/maps/jacksboro_ridge.tif
  origin: null        # [lon, lat] of the local frame's origin (WGS84 degrees); null: the raster's centre
  origin_crs: lonlat  # lonlat | raster: origin in the raster's own CRS units (easting, northing)
  margin_m: 100.0
  max_fill_m: 100.0
  band: 1
  height_scale: 1.0  # e.g. 0.3048 for a DEM in feet
  height_offset_m: 0.0
quad_margin_m: 1.0
load_margin_m: 0.3
