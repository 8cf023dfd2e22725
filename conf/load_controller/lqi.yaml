# The report's future work: integrated position errors as LQR states (gains recomputed).
defaults:
  - lqr
  - _self_
integral: augmented
