# Report §3.1, Table 4: LQR on the eq. 12 model, eq. 16 position integral (K_pI = 0.075).
_target_: slcli.control.lqr.LqrLoadController
state_weights: [100, 100, 100, 400, 400, 400, 4, 4, 4, 4, 4, 4]
input_weights: [400, 400, 400, 625, 625, 625]
design_model: report     # report (+A_l/m_l as printed, reproduces eq. 36) | physical
integral: report         # report (eq. 16) | augmented (LQI) | none
integral_gain: 0.075
integral_weights: [10.0, 10.0, 10.0]
integral_limit_ms: 40.0      # anti-windup |int e_p| [m s]: K_pI * 40 = 3 N of integral force
feedforward: full        # full: m_l (g e_z + a_des) + A_l v_des | gravity: eq. 16 + m_l g e_z only
