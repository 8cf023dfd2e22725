# Plant parameters drawn around Tables 1-3 for a Monte-Carlo study (+study=monte_carlo): 5-10 %
# on the physical constants, centimetres on the geometry; each normal, truncated at 3 sigma and
# to physical values. The controllers keep the nominal design. See slcli/scenario/uncertainty.py.
_target_: slcli.scenario.uncertainty.ParameterUncertainty
truncate_sigmas: 3.0
parameters:
  load_mass_kg: {relative: 0.10}
  load_inertia_kgm2: {relative: 0.10}
  load_cg_offset_m: {absolute: 0.02}
  cable_stiffness_Npm: {relative: 0.10}
  cable_damping_Nspm: {relative: 0.10}
  cable_length_m: {absolute: 0.03}
  load_attachment_m: {absolute: 0.01}
  quad_attachment_m: {absolute: 0.01}
  quad_mass_kg: {relative: 0.05}
  motor_time_constant_s: {relative: 0.10}
  lift_constant: {relative: 0.05}
