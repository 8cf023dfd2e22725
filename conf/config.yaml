# slcli primary config. Every value can be overridden on the command line, e.g.
#   slcli run scenario=offset_attachment allocation=least_norm sim.dt_s=0.0005
defaults:
  - slcli_schema
  - plant: report
  - load_controller: lqr
  - allocation: nullspace_qp
  - quad_controller: geometric
  - terrain: none
  - wind: none
  - uncertainty: none
  - fault: none
  - design: null         # a whole control stack by name (conf/design), none: the groups above
  - scenario: nominal
  - sim: default
  - logging: default
  - override hydra/launcher: local_parallel
  - override hydra/job_logging: none   # slcli prints; no empty hydra_app.log in every run dir
  - _self_

hydra:
  run:
    dir: results/runs/${scenario.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  output_subdir: null   # .hydra/ is written by the run itself once it holds the run dir's lock
  hydra_logging:
    loggers:   # libraries that log through the root logger Hydra sets up (on stdout):
      alembic:   # (imported by Optuna's storage) each plugin it sets up, at INFO
        level: WARNING
      rasterio:   # GDAL's own messages about a file slcli then refuses in one line
        level: CRITICAL
  job:
    chdir: false
  sweeper:   # one job that cannot be composed gets its row instead of aborting the sweep
    _target_: hydra_plugins.slcli_plugins.sweeper.PerJobBasicSweeper
  callbacks:
    sweep_summary:
      _target_: slcli.app.sweep_callback.SweepSummaryCallback
