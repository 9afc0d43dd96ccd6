# eha datasheet: what is measured and how. SI units. `eha datasheet --set KEY=VALUE` overrides
# a key; docs/datasheet.md says what each measured number means. The control period is the
# plant's tick of the params file (eha_plant rate).
# Frequency response setpoint -> position, by stepped sines (one frequency at a time)
frequency_min: 0.5              # Hz
frequency_max: 200.0            # Hz, below half the control rate (500 Hz at 1 kHz)
frequencies: 20                 # log-spaced (any frequency: each fitted over whole periods of its sine)
amplitudes: [1.0e-4, 1.0e-3, 1.0e-2, 4.0e-2]   # m: 0.1 %, 1 %, 10 % and 40 % of the stroke
# Dynamic stiffness -F_ex / x, setpoint held
force_amplitude: 2000.0         # N, the sine of the external force (a fifth of the paper's load)
stiffness_frequency_min: 0.05   # Hz, low enough to show the integral action
resonance_span: 0.15            # the stiffness also at +/- 15 % around the linear model's resonance ...
resolution: 0.005               # ... 0.5 % apart; a -90 deg phase jump is bracketed this closely
phase_step: 30.0                # deg: two points further apart in phase bracket a jump, not a crossing
# Each frequency: settle, then fit whole periods
settle_time: 3.0                # s, at least (the loop's slowest mode is ~3 s, its residue small)
settle_periods: 2               # periods, at least
measure_time: 0.5               # s, at least
measure_periods: 3              # periods, at least
# Limits
rate_step: 0.04                 # m: the no-load rate limit is the peak velocity of a step this large
# stall force: the largest opposing force held, by bisection; each level ramped up, then held
stall_ramp_time: 1.0            # s
stall_hold_time: 1.0            # s
stall_yield: 1.0e-3             # m: a force is not held once the piston yields this much
stall_resolution: 50.0          # N
threshold_window: 0.1           # s: a step moves the piston when it travels half of it in this time
threshold_min: 1.0e-7           # m: the steps tried, log-spaced from here ...
threshold_max: 1.0e-3           # m: ... to here
threshold_steps_per_decade: 20
accuracy_load: 10000.0          # N: the steady load of the accuracy test (the paper's)
accuracy_time: 3.0              # s: the load at 0.1 s, the error over the last second
# Holding steady loads, per controller (fixed, gain-variable): setpoint 0, the load from 0.1 s
hold_loads: [-15000.0, -5000.0, 2000.0, 5000.0, 10000.0, 15000.0]   # N
hold_time: 20.0                 # s
hold_settle_time: 5.0           # s: the peak-to-peak from then on
hold_last: 2.0                  # s: the slips counted over the last seconds
hold_slip_speed: 1.0e-3         # m/s: a slip, |v| rising through it
