"""The three control levels of report §3: load wrench (LQR), allocation, quadrotor control."""
