# The paper's test stand (SPEC §1); grain_mass and gravity are top-level keys.
beam_mass: 0.3258            # kg, reduced beam mass m_s
stiffness: 427.6             # N/m, k_s
damping: 0.56                # N s/m, c_s
grain_radius: 0.0085         # m, r (closed height 2r = 0.017 m)
max_height: 5.0              # m, ceiling travel limit
grain_youngs: 3.5e9          # Pa, PLA
grain_poisson: 0.36
wall_youngs: 3.5e9           # Pa, PLA walls (printed container)
wall_poisson: 0.36
contact_damping_factor: 2.0  # c_c = factor sqrt(k_c m_g)
