# Closed-loop controllers and the actuator (Sec. 2.2, 3.7).
duration: 15.0               # s
schedule: []                 # [[t, A], ...]; empty: the top-level amplitude throughout
actuator_time: 0.3           # s per ceiling move (the paper's motor)
max_speed: null              # m/s, optional limit
measure_periods: 3
deadband: 0.1                # measured mode: skip moves under 10 % of the height (0: the paper's)
detection_threshold: 0.05
search_step: 0.25            # m, first step of the search controller
search_wait_periods: 10
settle_band: 0.05
model_stiffness_error: 0.0   # model-based controller: k_s of its model off by this fraction
compute_delay: 0.7           # s of simulated time a model-based decision takes (the paper's stand)
measured_delay: false        # true: wait the decision's measured wall-clock time instead (not reproducible)
