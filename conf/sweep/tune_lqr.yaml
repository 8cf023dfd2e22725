# @package _global_
# Multi-objective tuning of the LQR weights (issue 14) with Hydra's Optuna sweeper (MOTPE).
# Each trial flies §5.3 (70 s), §5.1 (40 s) and a kicked hover (20 s) with its load_controller
# and returns three objectives, all minimised (slcli.analysis.tuning): the §5.3 attitude error
# RMS over 60-70 s [deg], the §5.3 separation violation after the disturbance [%] and the §5.1
# separation violation [%]. The sweep dir gets sweep_summary.csv, pareto.png (the report's design
# starred), report_design.json and tuning_targets.csv (which of the issue's targets each meets).
# This search space is the second study's: a first, 64-trial study over both design models and
# K_pI in [0.02, 0.3] found no trial meeting every target (the report's +A_l/m_l model never
# settled after the §5.3 step, slow integrals left the position off by > 5 cm) and led to it.
#   slcli run +sweep=tune_lqr                     (32 trials; serially: hydra/launcher=basic)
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
  design_model: physical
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
    # Optuna, checked (n_trials, n_jobs >= 1; its results file whole or absent) and holding the
    # sweep dir (the primary config names slcli's per-job basic sweeper)
    _target_: hydra_plugins.slcli_plugins.sweeper.CheckedOptunaSweeper
    direction: [minimize, minimize, minimize]
    study_name: tune_lqr
    storage: null
    n_trials: 32
    n_jobs: 4
    sampler:
      seed: 15
      n_startup_trials: 8
    params:  # R's force weight stays at the report's 400: only the ratios Q/R shape the gains
      params.q_position: tag(log, interval(30, 1000))
      params.q_attitude: tag(log, interval(100, 3000))
      params.q_velocity: tag(log, interval(5, 400))
      params.q_rate: tag(log, interval(0.04, 40))
      params.r_moment: tag(log, interval(100, 3000))
      load_controller.integral_gain: tag(log, interval(0.05, 0.4))
      load_controller.design_model: choice(physical)  # as the study ran it (one choice)
