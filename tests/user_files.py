"""Files as users write them, for the tests."""

HOLD = """# a user's own: other run names, no figure, no claims, a hold at 0 under 5 kN
hold:
  kind: hold
  duration: 1.0
  control_period: 1.0e-3
  load: {kind: step, start: 0.1, value: 5000.0}
  runs:
    fixed: {controller: {mode: fixed}}
    gain_variable: {controller: {mode: gain_variable}}
  metrics: {settle_time: 0.5, last: 0.5, slip_speed: 1.0e-3}
"""
