# @package _global_
# Beyond the paper: the designer's map over (A, mu, g) and the height predictor's training set
# (pipelines.studies.train_predictor). Decision-only rows (control_mode=decision: SM, loop, search and
# efficiency, no closed loop): 32 log-spaced A x 20 mu x 4 g = 2,560 points.
name: design_map
figures: [design_map]
control_mode: decision
plant:
  max_height: 60.0   # Eq. (15) asks for 41.6 m at A = 0.9 m, mu = 0.05
hydra:
  sweeper:
    params:
      gravity: 0.0,1.62,3.71,9.81
      grain_mass: 0.05,0.07105,0.09211,0.1132,0.1342,0.1553,0.1763,0.1974,0.2184,0.2395,0.2605,0.2816,0.3026,0.3237,0.3447,0.3658,0.3868,0.4079,0.4289,0.45
      amplitude: 0.0025,0.003023,0.003655,0.004419,0.005343,0.00646,0.007811,0.009444,0.01142,0.01381,0.01669,0.02018,0.0244,0.02951,0.03568,0.04314,0.05216,0.06306,0.07625,0.09219,0.1115,0.1348,0.163,0.197,0.2382,0.2881,0.3483,0.4211,0.5092,0.6156,0.7444,0.9
