# submitit's local executor: the cluster path without a cluster (tests, a workstation).
kind: submitit_local
points_per_task: null        # points per task; null: the points split over the machine's cores
timeout_min: 30
cpus_per_task: 1
flush_s: 60                  # a task writes its rows at least this often (s): what a killed task can lose
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
