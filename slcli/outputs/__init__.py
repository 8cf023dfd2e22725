"""Outputs of a run: metrics and summary, the MCAP log, figures."""
