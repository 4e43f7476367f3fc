# @package _global_
# Unknown-system experiment 3 of Sec. 2.2 (Figs. 9-12)
grain_mass: 0.2
amplitude: 0.02
