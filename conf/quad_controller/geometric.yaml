# Report §3.3, Table 4: geometric force-tracking controller with attitude-error integral.
_target_: slcli.control.geometric.GeometricForceController
attitude_gain: 1.1
rate_gain: 0.2
integral_gain: 0.5
integral_limit: 1.0
reference_x: [1.0, 0.0, 0.0]
feedforward: load_desired   # eq. 23 with the load's desired velocity/acceleration | none
trim_integral: true         # e_RI trimmed to the offset moment at start | false: zero (report)
