# @package _global_
# How much of the model-based controller's reduction survives a model whose stiffness is 10 % off
# and a slower actuator, on stand case 1 (A = 0.01, mu = 0.2). See robustness_sensor.
name: robustness_model
figures: []   # its table only
grain_mass: 0.2
amplitude: 0.01
control_mode: model
hydra:
  sweeper:
    params:
      control.model_stiffness_error: -0.1,0.0,0.1
      control.actuator_time: 0.3,0.6,1.0
