# Local parallel sweeps: Hydra's joblib launcher's settings (n_jobs: -1, one worker per core), the
# workers forked from the sweep's process on Linux (joblib's loky elsewhere), every job isolated:
# a value that cannot be composed or a job whose process dies gets its own row. The launcher
# prints one line per finished job and a progress bar (sim.progress) in place of joblib's.
defaults:
  - joblib
_target_: hydra_plugins.slcli_plugins.launcher.IsolatingJoblibLauncher
verbose: 0
