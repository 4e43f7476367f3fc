# Integrator policy and open-loop run length.
rtol: 1.0e-5
atol: 1.0e-8
max_step: 0.01               # s
contact_step_fraction: 0.02  # first contact step, fraction of the Hertz contact time
max_steps: 5000000
duration: 10.0               # s, closed/fixed runs from rest
trace_rate: 200.0            # Hz, stored trajectory trace
