# @package _global_
# Paper case 2 (SPEC §9)
grain_mass: 0.2
amplitude: 0.01
