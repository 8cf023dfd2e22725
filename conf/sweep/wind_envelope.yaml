# @package _global_
# Failure probability against the mean wind speed (docs/wind.md §6): one Monte-Carlo study of
# the §5.1 maneuver (typical uncertainty) per design, turbulence and mean speed, from still air
# to the static limit (slcli feasibility mode=wind: 11.2-12.3 m/s); the wind blows towards +x
# and rises over its first 10 s. Per job: failure_probability and its 95 % Wilson interval.
#   slcli run +sweep=wind_envelope [study.samples=20]
# -> sweep_summary.csv / .md, wind_envelope.png and wind_envelope.md (one table).
defaults:
  - /study@_global_: monte_carlo_nominal
  - _self_
params:
  wind_speed_mps: 0.0
wind:
  mean_mps: ["${params.wind_speed_mps}", 0.0, 0.0]
  onset_s: 10.0
  intensity: null
  wind_at_6m_mps: 0.0  # W_20 [m/s]: 0 steady, 7.72 light (15 kt), 15.43 moderate (30 kt)
study:
  samples: 20
  workers: 1           # one study per Hydra job, the jobs over the cores
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: report_design,tuned,wind_robust
      wind.wind_at_6m_mps: 0.0,7.716,15.433
      params.wind_speed_mps: 0,2,4,6,8,10,12
sweep_plots:
  - name: wind_envelope
    x: params.wind_speed_mps
    metric: failure_probability
    low: failure_probability_low
    high: failure_probability_high
    group: experiment
    panels: wind.wind_at_6m_mps
    title: "P(failure), 95 % Wilson, vs mean wind speed [m/s]; panels: W_20 [m/s]"
