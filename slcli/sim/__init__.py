"""Simulation: the System, the multi-rate loop, the compiled kernel, trim, run log."""
