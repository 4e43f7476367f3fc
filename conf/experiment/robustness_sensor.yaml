# @package _global_
# How much of the measured-response controller's reduction survives sensor noise (0, ~1 %, ~5 % of
# the ~0.04 m controlled response) and a slower actuator, on stand case 1 (A = 0.01, mu = 0.2).
# Its partner robustness_model varies the model instead: this controller has none, and the
# model-based one never reads the laser, so a product of both knobs would repeat every point.
name: robustness_sensor
figures: []   # its table only
grain_mass: 0.2
amplitude: 0.01
control_mode: measured
hydra:
  sweeper:
    params:
      sensor.noise_std: 0.0,0.0004,0.002
      control.actuator_time: 0.3,0.6,1.0
