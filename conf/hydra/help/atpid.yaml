# `python -m pipelines.sweep --help` (atpid-sweep --help): every key with its unit and range.
app_name: atpid-sweep
header: |
  atpid-sweep (python -m pipelines.sweep): one job is one operating point of the ATPID; -m sweeps.
    atpid-sweep grain_mass=0.1,0.2,0.3 -m        the main use
    atpid-sweep +experiment=mass_sensitivity -m  a paper study (conf/experiment/)
    atpid-sweep control_mode=fixed height=0.39   a single run (data/runs/<name>/)
footer: |
  Results: data/sweeps/<name>/results.parquet (units of every column in its metadata).
  Hydra's own options: --hydra-help. Shell completion: --shell-completion install=bash.
template: |
  ${hydra.help.header}
  Top-level keys (SI units):
    amplitude=0.02         base excitation amplitude A, m, > 0
    grain_mass=0.1         grain mass as a fraction mu of the whole mass, in (0, 1)
    gravity=9.81           m/s^2, >= 0 (0 switches gravity off)
    control_mode=model     closed | fixed | measured | model | search
    height=null            container height for control_mode=fixed, m, in [2r, plant.max_height]
    frequency=null         excitation frequency, Hz, > 0 (null: the closed-damper resonance, Eq. 19)
    name=<timestamp>       the sweep's folder data/sweeps/<name>/
    resume=same_code       same_code | reuse_stale | never (re-running into a name)
    figures=[...]          the figures the report draws from the sweep (sensitivity, tuning, schedule,
                           stand_responses, closed_loops, controllers)

  Groups (choose with group=option; set a key with group.key=value):
    plant=paper            beam_mass kg, stiffness N/m, damping N s/m, grain_radius m,
                           max_height m, grain_youngs Pa, grain_poisson, wall_youngs Pa,
                           wall_poisson (in (-1, 0.5)), contact_damping_factor (paper 2.0); all > 0
    sim=default            rtol, atol (m, m/s), max_step s, contact_step_fraction, max_steps
                           (integer), duration s (closed/fixed runs), trace_rate Hz; all > 0
    pca=paper              cm_duration s, max_iterations (integer), transient_periods (>= 0),
                           phase_before, phase_after (periods), gamma (periods),
                           amplitude_periods, fixed_point_tolerance (fraction); all > 0
    objective=robust|paper measure (robust | paper), transient_periods (integer >= 0),
                           window_periods (integer >= 2): periods of the robust measure
    tuning=cliff|paper     method (cliff | paper), step_fraction, turn_divisor, tolerance,
                           height_tolerance (fractions), probes (integer >= 0), probe_ratio (> 1),
                           max_iterations (integer >= 1)
    control=paper          duration s, schedule [[t s, A m], ...], actuator_time s, max_speed m/s
                           (null: none), measure_periods (integer), deadband (fraction >= 0),
                           detection_threshold, search_step m, search_wait_periods (integer),
                           settle_band, model_stiffness_error (in (-1, 1)), compute_delay s (>= 0),
                           measured_delay (true: wall-clock delay, not reproducible)
    sensor=laser           rate Hz (> 0), noise_std m (>= 0), seed (integer)
    record=default|rerun   rerun (true|false), mode (file | live), rate Hz, connect_url,
                           live_batch s (simulated time per live send), sweep_view (true: sweep.rrd)

  Every group and its options (+experiment=NAME and +case=NAME add one):
  $APP_CONFIG_GROUPS
  ${hydra.help.footer}
