"""I/O at the edges of a run: atomic files, MCAP logs, tables."""
