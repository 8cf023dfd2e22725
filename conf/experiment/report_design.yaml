# @package _global_
# The report's design as shipped (the defaults, nothing changed): an overlay to name it beside
# the others in a sweep over designs (+sweep=wind_envelope).
