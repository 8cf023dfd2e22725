# Tables 1-2 with four quadrotors, one cable at each top corner of the load (scenario=quad_failure).
# Quadrotors 0-3: front-left, front-right, rear-right, rear-left (load body x forward, y left).
defaults:
  - report
  - _self_
team:
  layout: explicit
  load_attachment_m: [[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, -0.2, 0.1], [-0.4, 0.2, 0.1]]
  quad_attachment_m: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
  cable_length_m: [3.0, 3.0, 3.0, 3.0]
