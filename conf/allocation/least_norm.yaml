# Eq. 20 only (no constraints; quadrotors may come closer than d_s).
_target_: slcli.control.allocation.LeastNormAllocator
model_offsets: true       # (the split ignores offsets; the hover trim reads this)
