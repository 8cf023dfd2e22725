# @package _global_
# The wind-robust design (+experiment=wind_robust, docs/wind.md §5): lqr_observer and the eq. 22
# allocation with its separation margin and move suppression.
# A control stack by one name, for sweeps over designs:  slcli run design=wind_robust ...
defaults:
  - /experiment@_global_: wind_robust
