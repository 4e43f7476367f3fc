# @package _global_
# How much reduction survives sensor noise (0, ~1 %, ~5 % of the ~0.04 m controlled response),
# a slower actuator, and a model whose stiffness is 10 % off (stand case 1: A = 0.01, mu = 0.2).
name: robustness
grain_mass: 0.2
amplitude: 0.01
hydra:
  sweeper:
    params:
      control_mode: measured,model
      sensor.noise_std: 0.0,0.0004,0.002
      control.actuator_time: 0.3,0.6,1.0
      control.model_stiffness_error: -0.1,0.0,0.1
