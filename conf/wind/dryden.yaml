# Steady wind plus Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797 low-altitude model), a frozen
# field advected by the mean wind (Taylor). See slcli/scenario/wind.py and README "Wind".
_target_: slcli.scenario.wind.DrydenWind
mean_mps: [3.0, 0.0, 0.0]  # world frame [m/s]
intensity: moderate        # light | moderate | severe: W_20 = 15 / 30 / 45 kt
wind_at_6m_mps: null       # W_20 [m/s]; replaces the preset's
height_m: null             # height above ground for sigma and L; null: the load's mean reference height
sigma_mps: null            # [u, v, w] [m/s]; replaces the low-altitude formulas
length_scale_m: null       # [u, v, w] [m]; replaces the low-altitude formulas
seed: 0                    # the realisation
points_per_length: 20.0    # field grid points per shortest length scale
onset_s: 0.0               # mean and turbulence rise linearly from still air over the first onset_s [s]
