# @package _global_
# A = 0.09 m, mu = 0.3: the paper's highest efficiency (Fig. 31, about 92 %)
grain_mass: 0.3
amplitude: 0.09
