# Tables 1-3 of the report (3 quadrotors, cables at the quadrotors' c.g.).
gravity_mps2: 9.81
quadrotor:
  mass_kg: 0.468
  arm_length_m: 0.225
  lift_constant: 2.98e-6
  drag_constant: 1.14e-7
  rotor_inertia_kgm2: 3.357e-5
  inertia_kgm2: [4.856e-3, 4.856e-3, 8.801e-3]
  drag_Nspm: [0.25, 0.25, 0.25]
  motor_time_constant_s: 0.01
  rotor_speed_max_radps: 1000.0
load:
  mass_kg: 0.4
  inertia_kgm2: [0.0017, 0.0057, 0.0067]
  drag_Nspm: [0.3, 0.3, 0.3]
  size_m: [0.8, 0.4, 0.2]
cable:
  _target_: slcli.model.cable.SpringDamperCable
  stiffness_Npm: 100.0
  damping_Nspm: 10.0
  damping: stretching_only
team:
  layout: explicit
  load_attachment_m: [[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]]
  quad_attachment_m: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
  cable_length_m: [3.0, 3.0, 3.0]
