# Closed-loop controllers and the actuator (Sec. 2.2, 3.7).
duration: 15.0               # s
schedule: []                 # [[t, A], ...]; empty: the top-level amplitude throughout
actuator_time: 0.3           # s per ceiling move (the paper's motor)
max_speed: null              # m/s, optional limit
measure_periods: 3
detection_threshold: 0.05
search_step: 0.25            # fraction of h_pred
search_wait_periods: 10
settle_band: 0.05
