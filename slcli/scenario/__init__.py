"""What is flown: trajectories (eq. 35), disturbances (eq. 38), terrain."""
