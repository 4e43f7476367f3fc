# @package _global_
# Unknown-system experiment 2 of Sec. 2.2 (Figs. 9-12)
grain_mass: 0.1
amplitude: 0.01
