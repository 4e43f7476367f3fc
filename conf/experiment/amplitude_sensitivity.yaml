# @package _global_
# Fig. 27: optimal height and PCA error against the excitation amplitude, mu = 0.1.
# The optimum grows linearly with A (about 20 A), so the ceiling's travel is widened here.
name: amplitude_sensitivity
figures: [sensitivity]   # Figs. 27-29; its closed loops are in the tables
grain_mass: 0.1
plant:
  max_height: 40.0
hydra:
  sweeper:
    params:
      amplitude: 0.0025,0.005,0.0075,0.01,0.015,0.02,0.03,0.05,0.07,0.09,0.1,0.15,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9
