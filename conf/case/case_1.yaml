# @package _global_
# Paper case 1 (SPEC §9)
grain_mass: 0.1
amplitude: 0.02
