# Gain tuning for the step and the load (Fig. 14): `eha tune FILE --out tuned.yaml`.
# objective: per scenario of config/scenarios.yaml, metric -> weight; each metric is divided by
# its value with the starting gains (the params file's), so the objective starts at the sum of
# the weights whatever the units. Minimised by differential evolution.
objective:
  step_load: {itae: 1.0, load_deviation_m: 1.0, overshoot_pct: 0.2}
gains:                          # controller keys of config/eha.yaml and their bounds
  kp: [2.0e+4, 1.2e+5]          # V/m
  ki: [0.0, 2.0e+5]             # V/(m s)
  kd: [0.0, 2.0e+3]             # V s/m
maxiter: 8                      # generations
popsize: 5                      # candidates per gain and generation
seed: 1
# robust: {study: tolerance.yaml, samples: 4}   # optional: the mean over a Monte Carlo set of plants
