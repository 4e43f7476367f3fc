# @package _global_
# Figs. 28, 30, 31: optimal height, PCA error and efficiency against mu and the amplitude.
name: mass_sensitivity
figures: [sensitivity]   # Figs. 27-31
plant:
  max_height: 40.0
hydra:
  sweeper:
    params:
      grain_mass: 0.1,0.15,0.2,0.25,0.3
      amplitude: 0.0025,0.005,0.01,0.02,0.03,0.05,0.09,0.1,0.2,0.3,0.5,0.9
