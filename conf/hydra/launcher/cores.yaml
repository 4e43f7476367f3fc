# The default launcher: joblib on both cores of the machine (hydra.launcher.n_jobs=N to change).
defaults:
  - joblib
n_jobs: 2
