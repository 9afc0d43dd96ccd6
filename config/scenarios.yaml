# The paper's results as headless closed-loop scenarios (`eha scenario NAME`).
# Each scenario: a setpoint and a load profile (eha_sim/experiments/profiles.py), a control period, and
# runs that differ only in what they override: `model` (nonlinear | linear), `plant` (keys of
# eha_plant in eha.yaml) and `controller` (keys of eha_controller). `metrics` holds the
# settings of the scenario's measures, `claims` the paper's statements it checks on them (by
# name: eha_sim/experiments/metrics.py CLAIMS; none when left out). Required: kind, duration,
# control_period, runs; figure and title are labels. SI units.
step_load:
  figure: Fig. 14
  title: Position response to a 10 mm step with a 10 kN load at 2.5 s
  kind: step_load
  claims: [settles_before_load, recovers_under_load]
  duration: 5.0
  control_period: 1.0e-3
  setpoint: {kind: step, start: 0.0, value: 0.01}
  load: {kind: step, start: 2.5, value: 1.0e+4}
  runs:
    nonlinear: {}
  metrics:
    settle_band: 0.02          # fraction of the step
refeeding:
  figure: Figs. 15/16
  title: Pressures under the 10 kN load step, linear model versus refeeding circuit
  kind: pressure
  claims: [refeeding_cuts_ripple, refeeding_holds_low_side, linear_low_side_negative]
  duration: 3.5
  control_period: 1.0e-3
  setpoint: {kind: step, start: 0.0, value: 0.01}
  load: {kind: step, start: 2.5, value: 1.0e+4}
  runs:
    with_refeeding: {}
    linear: {model: linear}
  metrics:
    load_time: 2.5
    # ripple: peak-to-peak of P1 - P2 from 20 ms after the load step (past the first
    # swings) to 100 ms after it, while the hydraulic resonance (~130 Hz) rings
    ripple_window: [2.52, 2.6]
low_velocity:
  figure: Fig. 17
  title: Friction-induced velocity oscillation on a 0.075 mm/s ramp, fixed PID
  kind: low_velocity
  claims: [stribeck_oscillates, viscous_follows_ramp]
  duration: 4.0
  control_period: 1.0e-3
  setpoint: {kind: ramp, start: 0.0, slope: 7.5e-5}
  load: {kind: "off"}
  # A moderate PI: with it the gain-variable PID of eq. (11) has room to raise the gain at
  # standstill (a stiff base PID gets worse when its gain is raised further).
  controller: {mode: fixed, kp: 3000.0, ki: 3000.0, kd: 0.0}
  runs:
    stribeck: {}
    viscous_only: {plant: {friction_model: viscous}}
  metrics:
    ramp_speed: 7.5e-5
friction_compensation:
  figure: Figs. 19/20
  title: Tracking of the 0.075 mm/s ramp, fixed versus gain-variable PID, same base gains
  kind: tracking
  claims: [gain_variable_cuts_error]
  duration: 4.0
  control_period: 1.0e-3
  setpoint: {kind: ramp, start: 0.0, slope: 7.5e-5}
  load: {kind: "off"}
  # K_v = 10 at standstill on this moderate PI (the node's default K_1 suits its stiffer PID)
  controller: {kp: 3000.0, ki: 3000.0, kd: 0.0, gain_k1: 9.0, gain_t: 1000.0}
  runs:
    fixed: {controller: {mode: fixed}}
    gain_variable: {controller: {mode: gain_variable}}
  metrics: {}
hold:
  figure: Holding
  title: Setpoint held under a steady 5 kN load from 0.1 s, fixed and gain-variable PID
  kind: hold
  claims: [holds_without_hunting]
  duration: 10.0
  control_period: 1.0e-3
  load: {kind: step, start: 0.1, value: 5000.0}
  runs:
    fixed: {controller: {mode: fixed}}
    gain_variable: {controller: {mode: gain_variable}}
  metrics:
    settle_time: 5.0            # s: the peak-to-peak from then on
    last: 2.0                   # s: the slips counted over the last seconds
    slip_speed: 1.0e-3          # m/s: a slip, |v| rising through it
internal_leakage:
  figure: Fault injection
  title: Pump internal leakage growing to x10 while the 10 kN load is held
  kind: fault
  claims: [loop_hides_leakage, motor_makes_up_leakage]
  duration: 6.0
  control_period: 1.0e-3
  setpoint: {kind: step, start: 0.0, value: 0.01}
  load: {kind: step, start: 2.5, value: 1.0e+4}
  runs:
    healthy: {}
    leaking: {plant: {faults: ["pump_internal_leakage size=10 start=3.0 ramp=2.0"]}}
  metrics:
    hold_window: [5.5, 6.0]     # the load held, the leakage at its full size
