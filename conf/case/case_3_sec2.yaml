# @package _global_
# Paper case 3 with the grain mass of Sec. 2.2 (A = 0.02 m, mu = 0.2; paper 0.198 m). See case_2_sec2.
grain_mass: 0.2
amplitude: 0.02
