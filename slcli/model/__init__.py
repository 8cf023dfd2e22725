"""The plant of report §2: quadrotors (eq. 1-7), the load (eq. 8-9) and the cables (eq. 10-11)."""
