# @package _global_
# Report §5.2: the §5.1 maneuver with the cables attached off the quadrotors' c.g. (eq. 37).
defaults:
  - nominal@scenario
  - _self_
scenario:
  name: offset_attachment
  description: "Report §5.2: §5.1 maneuver, cable attachment offsets of eq. 37."
plant:
  team:
    quad_attachment_m: [[0.05, 0.04, -0.02], [-0.02, -0.05, -0.05], [-0.04, 0.05, -0.04]]
