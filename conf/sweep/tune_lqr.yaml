# @package _global_
# Multi-objective tuning of the LQR weights (issue 14) with Hydra's Optuna sweeper (MOTPE).
# Each trial flies §5.3 (70 s), §5.1 (40 s) and a kicked hover (20 s) with its load_controller
# and returns three objectives, all minimised (slcli.analysis.tuning): the §5.3 attitude error
# RMS over 60-70 s [deg], the §5.3 separation violation after the disturbance [%] and the §5.1
# separation violation [%]. The sweep dir gets sweep_summary.csv, pareto.png (the report's design
# starred), report_design.json and tuning_targets.csv.
#   slcli run +sweep=tune_lqr hydra.sweeper.n_trials=64   (serially: hydra/launcher=basic)
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: motpe
params:  # the trial's weights; Q = diag(position x3, attitude x3, velocity x3, rate x3)
  q_position: 100.0
  q_attitude: 400.0
  q_velocity: 4.0
  q_rate: 4.0
  r_force: 400.0
  r_moment: 625.0
load_controller:
  state_weights:
    - ${params.q_position}
    - ${params.q_position}
    - ${params.q_position}
    - ${params.q_attitude}
    - ${params.q_attitude}
    - ${params.q_attitude}
    - ${params.q_velocity}
    - ${params.q_velocity}
    - ${params.q_velocity}
    - ${params.q_rate}
    - ${params.q_rate}
    - ${params.q_rate}
  input_weights:
    - ${params.r_force}
    - ${params.r_force}
    - ${params.r_force}
    - ${params.r_moment}
    - ${params.r_moment}
    - ${params.r_moment}
tune:
  study: tune_lqr
logging:
  mcap: false
  figures: false
  table: false
sim:
  progress: false
hydra:
  mode: MULTIRUN
  sweeper:
    direction: [minimize, minimize, minimize]
    study_name: tune_lqr
    storage: null
    n_trials: 64
    n_jobs: 4
    sampler:
      seed: 14
      n_startup_trials: 16
    params:  # R's force weight stays at the report's 400: only the ratios Q/R shape the gains
      params.q_position: tag(log, interval(10, 1000))
      params.q_attitude: tag(log, interval(40, 4000))
      params.q_velocity: tag(log, interval(0.4, 400))
      params.q_rate: tag(log, interval(0.04, 40))
      params.r_moment: tag(log, interval(60, 6000))
      load_controller.integral_gain: tag(log, interval(0.02, 0.3))
      load_controller.design_model: choice(report, physical)
