# @package _global_
# Beyond the paper: Sec. 3.7's schedule under the model-based controller whose decisions start
# from the height predictor (pca.start=learned), beside the PCA mode of +experiment=schedule.
# The decision's simulated delay is the learned decision's compute, rounded up (it measures
# 5-20 ms, reports/benchmark.md, section "predictor"), where the paper's stand took 0.7 s.
defaults:
  - schedule
name: schedule_learned
figures: [schedule_learned]
pca:
  start: learned
control:
  compute_delay: 0.02
hydra:
  sweeper:
    params:
      control_mode: closed,model
