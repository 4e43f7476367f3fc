# @package _global_
# A few small points of every path, for CI: python -m pipelines.sweep +experiment=smoke -m
name: smoke
pca:
  cm_duration: 2.0
  max_iterations: 3
tuning:
  max_iterations: 3
sim:
  duration: 2.0
control:
  duration: 3.0
  compute_delay: 0.02
hydra:
  sweeper:
    params:
      grain_mass: 0.1,0.3
      amplitude: 0.02,0.09
      gravity: 9.81,0.0
