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
# Robustness: gains that break one of these cost a penalty, whatever their metrics, and
# `eha tune` refuses to write a file when the best gains still break one.
hold:                           # both PIDs at rest holding these loads (scenario hold)
  scenario: hold
  loads: [-10000.0, 5000.0, 10000.0]
  peak_to_peak: 1.0e-5          # m, at most, from its settle_time on, and no slip at the end
margins:                        # the linear loop, fixed and gain-variable at standstill
  sensitivity_peak: 2.2         # at most
  gain_margin_db: 6.0           # at least
  phase_margin_deg: 30.0        # at least
