# @package _global_
# The control designs side by side on the report's three scenarios (§5.1-5.3): the report's LQR,
# the tuned LQR, the wind-robust design, the wrench MPC and the cable-force MPC (conf/design),
# each with its separation violation, settling time, attitude RMS and cost per period
# (control_time_median_us).
#   slcli run +sweep=controllers
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      design: lqr,lqr_tuned,wind_robust,mpc,mpc_forces
      scenario: nominal,offset_attachment,constant_velocity_disturbance
sweep_plots:
  - name: violation_by_design
    x: design
    metric: separation_violation_max_pct
    group: scenario
    title: "Max separation violation per control design"
  - name: attitude_rms_by_design
    x: design
    metric: att_err_rms_deg
    group: scenario
    title: "Attitude error RMS per control design"
  - name: cost_by_design
    x: design
    metric: control_time_median_us
    group: scenario
    title: "Control cost per period (median) per design"
