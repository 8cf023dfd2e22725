# A load controller from slcli/control/templates/load_controller_template.py (copied as
# my_load_controller.py somewhere on PYTHONPATH):   slcli run load_controller=my_load_controller
_target_: my_load_controller.TemplateLoadController
position_gain_Npm: 0.5
velocity_gain_Nspm: 0.66
attitude_gain_Nmprad: 0.8
rate_gain_Nmsprad: 0.13
preview_steps: 1
