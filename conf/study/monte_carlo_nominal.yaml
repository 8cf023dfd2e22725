# @package _global_
# The Monte-Carlo study of +study=monte_carlo on the report's §5.1 (nominal) maneuver.
defaults:
  - monte_carlo
  - override /scenario: nominal
