# @package _global_
# Sec. 3.7: A = 0.02 -> 0.01 -> 0.015 m every 5 s, mu = 0.1, closed damper at the start.
name: schedule
figures: [schedule, controllers]   # Figs. 25-26
grain_mass: 0.1
amplitude: 0.02
control:
  duration: 15.0
  schedule: [[0.0, 0.02], [5.0, 0.01], [10.0, 0.015]]
hydra:
  sweeper:
    params:
      control_mode: closed,measured,model,search
