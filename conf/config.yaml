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
  - scenario: nominal
  - sim: default
  - logging: default
  - override hydra/launcher: local_parallel
  - _self_

hydra:
  run:
    dir: results/runs/${scenario.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    sweep_summary:
      _target_: slcli.app.sweep_callback.SweepSummaryCallback
