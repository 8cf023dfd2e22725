# The study presets' air: light Dryden turbulence (W_20 = 15 kt) without a mean wind, rising
# from still air over the first 10 s (the runs start from a still-air trim). The report's design
# fails 14 of 20 such samples (docs/wind.md §6): a study in it measures something, where a mean
# wind of 2 m/s or more fails it in 19-20 of 20. Any wind= choice replaces it whole.
defaults:
  - dryden
  - _self_
mean_mps: [0.0, 0.0, 0.0]
intensity: light
onset_s: 10.0
