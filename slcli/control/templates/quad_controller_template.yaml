# A quadrotor controller from slcli/control/templates/quad_controller_template.py (copied as
# my_quad_controller.py somewhere on PYTHONPATH):   slcli run quad_controller=my_quad_controller
_target_: my_quad_controller.TemplateQuadrotorController
natural_frequency_radps: 15.0
damping_ratio: 0.7
inertia_kgm2: 4.856e-3
integral_gain: 0.5
integral_limit_rads: 1.0
trim_integral: true
