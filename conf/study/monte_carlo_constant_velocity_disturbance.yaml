# @package _global_
# The Monte-Carlo study of +study=monte_carlo on the report's §5.3 (constant velocity with the
# filtered step disturbance) maneuver.
defaults:
  - monte_carlo
  - override /scenario: constant_velocity_disturbance
