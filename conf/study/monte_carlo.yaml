# @package _global_
# Monte-Carlo study: N samples of the chosen scenario with the plant drawn around its
# nominal values (uncertainty: typical, 5-10 %) in light Dryden turbulence without a mean wind,
# rising over the first 10 s (the report's design failed 14 of 20 such samples, docs/wind.md
# §6; with a mean wind of 2 m/s or more it fails 19-20 of 20, which measures nothing);
# controllers keep their nominal design. One Hydra job; the samples run over all cores.
#   slcli run +study=monte_carlo study.samples=1000 study.seed=1 [scenario=...] [overrides]
#   slcli run +study=monte_carlo study.only=17          # sample 17 alone, with its full log
#   slcli run -m +study=monte_carlo study.shards=4 study.shard=0,1,2,3 hydra/launcher=submitit_slurm
defaults:
  - override /wind: light_turbulence   # wind=none, wind=dryden ... replace it whole
  - override /uncertainty: typical
study:
  _target_: slcli.analysis.study.StudySettings  # its fields' allowed values: see there
  samples: 100
  seed: 0
  only: null          # rerun sample i alone with its full log (MCAP, figures)
  shard: 0            # this job runs samples i with i % shards == shard
  shards: 1
  keep_logs: none     # none | worst: also write the full logs of the keep_worst worst samples
  keep_worst: 3
  worst_by: separation_min_m  # lowest is worst
  failure_below:      # a sample fails when its status is not ok or a metric crosses a limit
    separation_min_m: 1.0
  failure_above: {}
  workers: 0          # 0: one per core
  chunk_size: 4
logging:
  mcap: false
  figures: false
