# The nominal plant (Tables 1-3): nothing is drawn.
_target_: slcli.scenario.uncertainty.ParameterUncertainty
parameters: {}
truncate_sigmas: 3.0
