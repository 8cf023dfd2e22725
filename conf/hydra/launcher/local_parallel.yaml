# Local parallel sweeps: Hydra's joblib launcher (one worker per core) reporting each finished
# job (joblib's progress lines: "Done k out of N | elapsed").
defaults:
  - joblib
verbose: 10
