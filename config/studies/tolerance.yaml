# Monte Carlo tolerance study of the step-and-load scenario (Fig. 14): how the response spreads
# when the oil, the leakages and the friction vary within their tolerances. `eha study FILE`.
scenario: step_load             # a scenario of config/scenarios.yaml
run: nonlinear                  # one of its runs (default: the first)
samples: 200                    # draws per grid point (no grid here: 200 runs)
seed: 1                         # the draws are numpy's PCG64 from this seed
# Keys of eha_plant or eha_controller (config/eha.yaml), each one of:
#   {normal: {std: S}}  around the base value, S in the key's unit
#   {uniform: {pct: P}} within +/- P % of the base value
#   {grid: [v1, v2, ...]} every value (grids multiply: each point gets `samples` draws)
vary:
  bulk_modulus: {normal: {std: 7.0e+7}}          # 700 MPa +/- 10 % (1 sigma): entrained air
  pump_internal_leakage: {uniform: {pct: 50}}    # wear
  jack_internal_leakage: {uniform: {pct: 50}}
  coulomb_friction: {uniform: {pct: 30}}         # seals, temperature
  static_friction: {uniform: {pct: 30}}
  moving_mass: {uniform: {pct: 10}}              # the load's mass
metrics: [rise_time_s, overshoot_pct, settling_time_s, load_deviation_m, load_recovery_s]
# Spec limits for the yield (fraction of runs within every limit): {min: N}, {max: N} or both
specs:
  rise_time_s: {max: 0.1}
  overshoot_pct: {max: 3.0}
  load_deviation_m: {max: 3.0e-3}
