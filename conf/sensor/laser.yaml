rate: 1000.0                 # Hz
noise_std: 0.0               # m
seed: 0
