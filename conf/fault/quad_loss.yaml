# Quadrotor `quad` (0-based) loses its rotors at `time_s`; with `release` it lets its cable go
# and falls. The team learns of it after `detection_delay_s` and re-allocates without it.
kind: quad_loss
quad: 1
time_s: 10.0
release: true
detection_delay_s: 0.1
