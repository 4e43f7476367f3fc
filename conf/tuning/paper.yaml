# The paper's precise tuning (Sec. 3.6), kept to reproduce its numbers: tuning=paper objective=paper.
method: paper
step_fraction: 0.1           # first step: 10 % of h_PCA
turn_divisor: 1.5            # step after the n-th turn: 10 % h_PCA / (1.5 n)
tolerance: 0.01              # stop when successive amplitudes change by < 1 %
height_tolerance: 0.005      # (cliff only)
probes: 3                    # (cliff only)
probe_ratio: 2.0             # (cliff only)
max_iterations: 12
