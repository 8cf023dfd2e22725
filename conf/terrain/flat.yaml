# Level ground (clearance rows present; with the margins below they never bind in the scenarios).
surface:
  _target_: slcli.scenario.terrain.surfaces.FlatTerrain
  height_m: 0.0
quad_margin_m: 1.0
load_margin_m: 0.3
