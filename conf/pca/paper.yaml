# The model-based loop (Sec. 3.4-3.5).
cm_duration: 5.0             # s per Complex Model run
max_iterations: 5
transient_periods: 5.0       # periods left out of the criteria check
phase_before: 0.05           # Eq. (3) window, periods before a zero crossing of the beam
phase_after: 0.25            # ... and after
gamma: 0.1                   # Eq. (5): contacts shorter than gamma T
amplitude_periods: 2.0       # steady amplitude over the last periods of a run
fixed_point_tolerance: 0.01   # stop when Eq. (39) returns the same height within 1 % (a fixed point)
start: pca                   # pca: the search starts from the loop | learned: from the height predictor (no loop)
learned_step: 0.03           # learned start: bracket the prediction at 1 +- 3 %
learned_runs: 6              # learned start: CM runs of the search at most (the prediction is one)
predictor: null              # learned start: a predictor file (train_predictor writes one); null: the shipped one
