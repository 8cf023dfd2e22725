# @package _global_
# The Monte-Carlo study of +study=monte_carlo on the report's §5.2 (offset attachment) maneuver.
defaults:
  - monte_carlo
  - override /scenario: offset_attachment
