# How a height is judged (default): the mean per-period amplitude over a settled window.
measure: robust
transient_periods: 10        # periods from the common start left out
window_periods: 40           # periods averaged (spread under 1e-6 start perturbations: 0 regular, <= ~3 % intermittent)
