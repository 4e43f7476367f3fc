# @package _global_
# The design map in small (under a minute on two cores): the whole map -> train -> use loop at
# a size to try it on. 5 log-spaced A x 3 mu x 2 g = 30 decision-only rows; train with
#   python -m pipelines.studies.train_predictor data/sweeps/design_map_small --heldout 10
# and use it with atpid.HeightPredictor.load(...) or pca.predictor=PATH.
name: design_map_small
figures: [design_map]
control_mode: decision
plant:
  max_height: 60.0
hydra:
  sweeper:
    params:
      gravity: 0.0,9.81
      grain_mass: 0.1,0.2,0.3
      amplitude: 0.01,0.01682,0.02828,0.04757,0.08
