# The §5.1 maneuver flown by four quadrotors (one per top corner of the load);
# quadrotor 1 (front-right) loses its rotors and releases its cable at t = 10 s, mid-maneuver.
defaults:
  - nominal
  - override /plant@_global_.plant: four_corners
  - override /fault@_global_.fault: quad_loss
  - _self_
name: quad_failure
description: "§5.1 maneuver with 4 quadrotors; quadrotor 1 lost (rotors off, cable released) at 10 s."
