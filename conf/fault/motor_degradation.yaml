# Rotor `rotor` of quadrotor `quad` keeps `efficiency` of its lift constant from `time_s` on.
kind: motor_degradation
quad: 1
rotor: 0
efficiency: 0.5
time_s: 10.0
