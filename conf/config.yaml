# atpid: one job = one operating point. Sweep with -m, e.g.
#   python -m pipelines.sweep grain_mass=0.1,0.2,0.3 -m
defaults:
  - config_schema
  - plant: paper
  - sim: default
  - pca: paper
  - tuning: cliff
  - objective: robust
  - control: paper
  - sensor: laser
  - record: default
  - override hydra/launcher: cores
  - override hydra/sweeper: atpid
  - override hydra/help: atpid
  - _self_

amplitude: 0.02          # base excitation amplitude A (m)
grain_mass: 0.1          # grain mass as a fraction of the whole mass
gravity: 9.81            # m/s^2; 0 switches gravity off
control_mode: model      # closed | fixed | measured | model | search
height: null             # container height for control_mode=fixed (m)
frequency: null          # excitation frequency (Hz); null: the closed-damper resonance, Eq. (19)
name: ${now:%Y-%m-%d_%H-%M-%S}   # the sweep's folder: data/sweeps/<name>/
resume: same_code        # re-run into a name: same_code skips points this code did | reuse_stale | never
figures: [sensitivity, tuning, closed_loops, controllers]   # what the report draws from it (pipelines.engine.config.FIGURES)

hydra:
  # a single run's point is checked before Hydra makes its folder (bad input leaves nothing)
  callbacks:
    check_run:
      _target_: pipelines.sweep.CheckRun
  # one voice for a sweep and a single run: the same prefix, the level where it is not INFO's
  hydra_logging:
    formatters:
      simple:
        format: "[%(asctime)s][atpid] %(message)s"
  job_logging:
    formatters:
      simple:
        format: "[%(asctime)s][atpid] %(message)s"
  run:
    dir: data/runs/${name}
  sweep:
    dir: data/sweeps/${name}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [name, experiment, record.mode, record.sweep_view, record.connect_url, resume, figures]
