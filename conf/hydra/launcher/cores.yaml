# The default: joblib's worker processes on both cores of the machine, each taking a chunk of
# points at a time (hydra.launcher.n_jobs=N to change; hydra/launcher=basic runs in one process).
kind: joblib
n_jobs: 2
points_per_chunk: null       # points a worker takes at a time; null: ~16 chunks per worker, at most 256
fan_out: auto                # auto: workers only where the work outweighs their start-up (judged on the
                             # first point); always: whatever the work
