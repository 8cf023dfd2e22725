# @package _global_
# Which quadrotor of the four is lost, and when along the §5.1 maneuver (the move runs
# from 0 to 20 s). Each job is the quad_failure scenario with fault.quad x fault.time_s.
#   slcli run +sweep=fault_timing
defaults:
  - override /scenario: quad_failure
scenario:
  duration_s: 40.0
logging:
  figures: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      fault.quad: 0,1,2,3
      fault.time_s: 2.0,5.0,10.0,15.0,20.0,30.0
sweep_plots:
  - name: post_fault_pos_err
    x: fault.quad
    y: fault.time_s
    metric: post_fault_pos_err_max_m
    title: "Post-fault max load position error [m]"
  - name: post_fault_att_err
    x: fault.quad
    y: fault.time_s
    metric: post_fault_att_err_max_deg
    title: "Post-fault max load attitude error [deg]"
  - name: fault_clearance
    x: fault.quad
    y: fault.time_s
    metric: fault_clearance_min_m
    title: "Closest approach of the falling vehicle [m]"
