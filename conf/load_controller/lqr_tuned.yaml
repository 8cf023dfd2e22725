# The LQR weights found by `slcli run +sweep=tune_lqr` (Hydra's Optuna sweeper, MOTPE,
# three objectives; see docs/results/tuning.md): trial 11 of the 32-trial study on the
# dissipative design model, after a 64-trial study over both design models (96 trials in all).
# Q = diag(q_position x3, q_attitude x3, q_velocity x3, q_rate x3), R = diag(400 x3, r_moment x3).
defaults:
  - lqr
  - _self_
state_weights: [774.670153, 774.670153, 774.670153, 101.920715, 101.920715, 101.920715,
                28.145264, 28.145264, 28.145264, 26.795071, 26.795071, 26.795071]
input_weights: [400.0, 400.0, 400.0, 452.270782, 452.270782, 452.270782]
design_model: physical
integral_gain: 0.397043      # K_pI (Table 4: 0.075)
integral_limit_ms: 40.0      # anti-windup |int e_p| [m s]: K_pI * 40 = 15.9 N of integral force
