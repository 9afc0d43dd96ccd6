# Variants of the paper's scenarios (config/scenarios.yaml) that show where a claim depends
# on a choice made here; docs/results.md quotes them. `eha scenario all --scenarios
# config/variants.yaml` prints their metrics and claims: some claims do not hold in them, as
# docs/results.md says, and the command then exits 1. tests/unit/test_scenarios.py asserts them.
ripple_first_swing:
  figure: Figs. 15/16
  title: Ripple window from 5 ms after the load step (the first swing in it)
  kind: pressure
  claims: [refeeding_cuts_ripple, refeeding_holds_low_side, linear_low_side_negative]
  duration: 3.5
  control_period: 1.0e-3
  setpoint: &step {kind: step, start: 0.0, value: 0.01}
  load: &load {kind: step, start: 2.5, value: 1.0e+4}
  runs: &models
    with_refeeding: {}
    linear: {model: linear}
  metrics: {load_time: 2.5, ripple_window: [2.505, 2.6]}
ripple_late:
  figure: Figs. 15/16
  title: Ripple window from 0.1 s to 1 s after the load step (the check valves' steps)
  kind: pressure
  claims: [refeeding_cuts_ripple, refeeding_holds_low_side, linear_low_side_negative]
  duration: 3.5
  control_period: 1.0e-3
  setpoint: *step
  load: *load
  runs: *models
  metrics: {load_time: 2.5, ripple_window: [2.6, 3.5]}
sign_friction:
  figure: Fig. 17
  title: The 0.075 mm/s ramp with the Stribeck curve of eq. (9) (sign) instead of eq. (10)
  kind: low_velocity
  claims: [stribeck_oscillates, viscous_follows_ramp]
  duration: 4.0
  control_period: 1.0e-3
  setpoint: &ramp {kind: ramp, start: 0.0, slope: 7.5e-5}
  load: &off {kind: "off"}
  plant: {friction_model: stribeck_sign}
  controller: {mode: fixed, kp: 3000.0, ki: 3000.0, kd: 0.0}
  runs:
    stribeck: {}
    viscous_only: {plant: {friction_model: viscous}}
  metrics: {ramp_speed: 7.5e-5}
stiff_pid_tracking:
  figure: Figs. 19/20
  title: The ramp with the stiff step-and-load PID of eha.yaml as the base gains
  kind: tracking
  claims: [gain_variable_cuts_error]
  duration: 4.0
  control_period: 1.0e-3
  setpoint: *ramp
  load: *off
  controller: {gain_k1: 9.0, gain_t: 1000.0}  # the K_v of Figs. 19/20 on the stiff gains
  runs: &controllers
    fixed: {controller: {mode: fixed}}
    gain_variable: {controller: {mode: gain_variable}}
scaled_pi_tracking:
  figure: Figs. 19/20
  title: The ramp scenario's PI with eq. (11) scaling the integral as well (scaled_terms pi)
  kind: tracking
  claims: [gain_variable_cuts_error]
  duration: 4.0
  control_period: 1.0e-3
  setpoint: *ramp
  load: *off
  controller: {kp: 3000.0, ki: 3000.0, kd: 0.0, scaled_terms: pi, gain_k1: 9.0, gain_t: 1000.0}
  runs: *controllers
