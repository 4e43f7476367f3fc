# submitit's local executor: the cluster path without a cluster (used by the tests).
defaults:
  - submitit_local
timeout_min: 30
cpus_per_task: 1
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
