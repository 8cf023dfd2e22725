# @package _global_
# Robust tuning of the wind-robust design with Hydra's Optuna sweeper (MOTPE): each trial flies
# the §5.1 maneuver for tune.samples draws of the typical uncertainty in each of tune.airs, and
# returns two objectives, both minimised (slcli.analysis.robust_tuning): the fraction of samples
# that failed (status not ok or two quadrotors within 1 m) and the CVaR of the load's largest
# attitude error over the worst quarter of the samples [deg]. Tuned: the observers' time
# constants, the spring across the cables and the allocation's move suppression. The sweep dir
# gets sweep_summary.csv, start_design.json (the design below on the same samples),
# robust_front.csv (the Pareto-optimal trials) and robust_pareto.png. Validate a chosen trial
# with a study of another seed (docs/wind.md §5).
#   slcli run +sweep=tune_robust                  (24 trials, 8 samples x 2 airs each)
defaults:
  - /experiment@_global_: wind_robust
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: motpe
  - _self_
tune:
  _target_: slcli.analysis.robust_tuning.RobustTrialSettings
  study: tune_robust
  samples: 8
  seed: 100            # the trials' draws; the validation studies use seed 0
  tail: 0.25
  separation_min_m: 1.0
  airs:
    - [wind=dryden, wind.intensity=light, "wind.mean_mps=[3.0,0.0,0.0]", wind.onset_s=10.0]
    - [wind=light_turbulence]
logging:
  mcap: false
  figures: false
  table: false
sim:
  progress: false
hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.slcli_plugins.sweeper.CheckedOptunaSweeper
    direction: [minimize, minimize]
    study_name: tune_robust
    storage: null
    n_trials: 24
    n_jobs: 2
    sampler:
      seed: 26
      n_startup_trials: 8
    params:
      load_controller.observer_time_constant_s: tag(log, interval(0.05, 1.0))
      load_controller.moment_observer_time_constant_s: tag(log, interval(0.1, 2.0))
      load_controller.cable_direction_gain_Npm: interval(0.0, 2.5)
      load_controller.cable_direction_damping_Nspm: interval(0.0, 3.0)
      allocation.move_weight: tag(log, interval(1.0, 60.0))
