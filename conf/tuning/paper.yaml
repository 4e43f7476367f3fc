# Precise tuning (Sec. 3.6).
step_fraction: 0.1           # first step: 10 % of h_PCA
turn_divisor: 1.5            # step after the n-th turn: 10 % h_PCA / (1.5 n)
tolerance: 0.01              # stop when successive amplitudes change by < 1 %
max_iterations: 12
