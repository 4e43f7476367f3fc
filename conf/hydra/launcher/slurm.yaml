# The same sweep on a SLURM cluster: python -m pipelines.sweep hydra/launcher=slurm ... -m
# One array task runs points_per_task points (a model-mode point takes ~0.15 s: 2000 points are
# ~5 min of work, where a task per point would be a task per 0.15 s).
kind: submitit_slurm
points_per_task: 2000
timeout_min: 60
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
array_parallelism: 64
partition: null              # set to your cluster's partition
flush_s: 60                  # a task writes its rows at least this often (s): what a killed task can lose
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
