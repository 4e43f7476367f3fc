# @package _global_
# Fig. 29: with and without gravity, mu = 0.1.
name: gravity_sensitivity
figures: [sensitivity]
grain_mass: 0.1
plant:
  max_height: 40.0
hydra:
  sweeper:
    params:
      gravity: 9.81,0.0
      amplitude: 0.0025,0.005,0.01,0.02,0.03,0.05,0.09,0.1,0.2,0.3,0.5,0.7,0.9
