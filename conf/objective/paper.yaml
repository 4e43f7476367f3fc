# The paper's measure (Sec. 3.6): half peak-to-peak over the last pca.amplitude_periods of a pca.cm_duration run.
measure: paper
transient_periods: 10        # (robust only)
window_periods: 40           # (robust only)
