# Cable `quad` snaps at `time_s`; its vehicle keeps flying and holds its position.
kind: cable_break
quad: 1
time_s: 10.0
detection_delay_s: 0.1
hold_natural_frequency_radps: 2.0
