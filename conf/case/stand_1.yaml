# @package _global_
# Unknown-system experiment 1 of Sec. 2.2 (Figs. 9-12)
grain_mass: 0.2
amplitude: 0.01
