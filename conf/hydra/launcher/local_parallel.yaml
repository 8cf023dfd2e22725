# Local parallel sweeps: Hydra's joblib launcher (one worker per core) reporting each finished
# job (joblib's progress lines: "Done k out of N | elapsed"), with every job isolated: a value
# that cannot be composed or a job whose process dies gets its own row.
defaults:
  - joblib
_target_: hydra_plugins.slcli_plugins.launcher.IsolatingJoblibLauncher
verbose: 10
