# @package _global_
# Paper case 2 with the grain mass of Sec. 2.2 (A = 0.01 m, mu = 0.1). Sec. 3.5 prints mu = 0.2 for
# case 2 and mu = 0.1 for case 3, but Sec. 2.2 defines them the other way round, and its 0.205 m
# is half of case 1's 0.3922 m, as the linear law of Fig. 27a gives for half the amplitude.
grain_mass: 0.1
amplitude: 0.01
