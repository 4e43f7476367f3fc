# The default height search: bracket from h_PCA, close on the cliff edge, probe the plateau above.
method: cliff
step_fraction: 0.1           # bracket in heights of ratio 1.1
turn_divisor: 1.5            # (paper only)
tolerance: 0.01              # a plateau height must beat the edge by 1 % to be taken
height_tolerance: 0.005      # locate the edge to 0.5 % of the height
probes: 3                    # plateau probes above the edge ...
probe_ratio: 2.0             # ... up to twice its height
max_iterations: 24           # CM runs of the search at most
