# A steady wind; the drag acts on the airspeed v - mean_mps.
_target_: slcli.scenario.wind.ConstantWind
mean_mps: [3.0, 0.0, 0.0]  # world frame [m/s]; +x: blowing towards +x
onset_s: 0.0               # the wind rises linearly from still air over the first onset_s [s]
