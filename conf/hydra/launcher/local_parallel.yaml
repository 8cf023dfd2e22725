# Local parallel sweeps: Hydra's joblib launcher (one worker per core), with every job isolated:
# a value that cannot be composed or a job whose process dies gets its own row. The launcher
# prints one line per finished job and a progress bar (sim.progress) in place of joblib's.
defaults:
  - joblib
_target_: hydra_plugins.slcli_plugins.launcher.IsolatingJoblibLauncher
verbose: 0
