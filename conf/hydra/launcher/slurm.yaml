# The same sweep on a SLURM cluster: python -m pipelines.sweep hydra/launcher=slurm ... -m
defaults:
  - submitit_slurm
timeout_min: 60
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
array_parallelism: 64
partition: null              # set to your cluster's partition
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
