# `python -m pipelines.sweep --help` (atpid-sweep --help): every key with its unit and range.
app_name: atpid-sweep
header: |
  atpid-sweep (python -m pipelines.sweep): one job is one operating point of the ATPID; -m sweeps.
    atpid-sweep grain_mass=0.1,0.2,0.3 -m        the main use
    atpid-sweep +experiment=mass_sensitivity -m  a paper study (conf/experiment/)
    atpid-sweep control_mode=fixed height=0.39   a single run (data/runs/<name>/)
footer: |
  Results: data/sweeps/<name>/results.parquet (units of every column in its metadata).
  Hydra's own options: --hydra-help. Shell completion: --shell-completion install=bash.
template: |
  ${hydra.help.header}
  Every key (SI units): key=default, what it is, and its range
  ${atpid_keys:}

  Every group and its options (+experiment=NAME and +case=NAME add one):
  $APP_CONFIG_GROUPS
  ${hydra.help.footer}
