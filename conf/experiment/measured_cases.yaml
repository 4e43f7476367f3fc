# @package _global_
# Sec. 2.2: the three stand experiments, closed damper at the start, 15 s, every controller.
name: measured_cases
figures: [stand_responses, controllers]   # Figs. 9-12, and the controllers side by side
control:
  duration: 15.0
sim:
  duration: 15.0   # the closed damper's own run as long as the closed loops
hydra:
  sweeper:
    params:
      +case: stand_1,stand_2,stand_3
      control_mode: closed,measured,model,search
