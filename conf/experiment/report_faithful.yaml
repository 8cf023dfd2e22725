# @package _global_
# The report's choices where slcli's defaults differ (docs/results/reproduction.md, "Modelling
# choices and report errata"); nothing else changes.   slcli run +experiment=report_faithful scenario=...
load_controller:
  design_model: report   # eq. 12 with the printed +A_l/m_l (the gains of eq. 36; also the default)
  feedforward: gravity   # eq. 16 as printed, plus the m_l g it needs to hover
allocation:
  model_offsets: false   # allocation and hover trim treat the cables as attached at the c.g.
quad_controller:
  trim_integral: false   # e_RI starts at zero ("the initial conditions were set to be zero")
