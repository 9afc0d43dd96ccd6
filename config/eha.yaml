# EHA virtual actuator: ROS 2 params file, one section per node. SI units throughout.
# The plant values start from a reconstruction of the paper's lost Table 1
# (docs/parameters.md); every deviation from it says why on its line.
eha_plant:
  ros__parameters:
    # The node (not the model): see docs/nodes.md, "Time".
    rate: 1000.0                     # Hz, plant tick = control period
    clock_mode: lockstep             # lockstep (plant owns /clock) | realtime (wall clock)
    real_time_factor: 0.0            # lockstep pacing: 0 = as fast as the nodes allow
    wait_for_load: true              # lockstep: wait each tick for the load node's force
    stop_time: 0.0                   # s of simulated time to run; 0 = forever
    model: nonlinear                 # nonlinear | linear (the conventional linear model)
    initial_position: 0.0            # m
    republish_period: 0.25           # s (wall): lockstep re-sends a tick nobody answered
    clock_divider: 10                # lockstep: /clock every N ticks (100 Hz); every state is stamped
    command_timeout: 0.01            # s (wall), real time: no voltage command for 10 ticks -> safe state (0 = off)
    max_external_force: 1.0e+5       # N: a larger external force is clamped (and counted); 10x the paper's load
    start_subscribers: 0             # tick 0 waits for this many /eha/joint_states subscribers
    start_recorders: 0               # lockstep: tick 0 waits for this many recorders in the handshake
    discovery_time: 3.5              # s (wall), lockstep: tick 0 no sooner (Fast DDS re-announces each node every 3 s)
    recorder_timeout: 10.0           # s (wall), lockstep: a recorder waited for that holds nothing more this long is dropped
    # Several actuators (docs/nodes.md, "Several actuators"): the topics are relative (eha/...),
    # so a namespace (-r __ns:=/left) moves them; one plant node may host several actuators on
    # one simulated clock, each under its name (left/eha/...), its joints prefixed "<name>_".
    joint_prefix: ""                 # prefix of the joint names (left_ -> left_piston, left_motor)
    actuators: []                    # names of hosted actuators; empty: one, in the node's namespace
    # Injected faults (docs/fault_injection.md), "[ACTUATOR/]NAME size=X [start=T] [ramp=R]
    # [end=E]" each, e.g. "pump_internal_leakage size=3 start=1 ramp=2" (on every hosted
    # actuator; "left/..." on actuator left only); settable while the node runs (the only
    # parameter that is), the ground truth on eha/injected_faults.
    faults: []
    # Motor, eq. (1); current protection of Fig. 2
    supply_voltage: 270.0            # V, paper
    winding_resistance: 0.4          # ohm
    winding_inductance: 1.5e-3       # H
    back_emf_constant: 0.215         # V s/rad, 270 V at 12000 r/min
    torque_constant: 0.215           # N m/A, = K_c in SI
    rotor_inertia: 1.3e-3            # kg m^2
    motor_viscous_friction: 2.0e-3   # N m s/rad
    current_limit: 60.0              # A
    # Pump, eqs. (2)-(3)
    pump_displacement: 2.0e-7        # m^3/rad
    pump_internal_leakage: 1.0e-13   # m^3/(s Pa)
    pump_external_leakage: 5.0e-14   # m^3/(s Pa)
    # Refeeding circuit and accumulator, eqs. (4)-(5)
    refeeding: true
    accumulator_initial_pressure: 1.0e6    # Pa
    accumulator_initial_gas_volume: 2.0e-4 # m^3
    polytropic_exponent: 1.4
    check_valve_pressure: [0.0, 2.0e4, 1.0e5, 5.0e5]   # Pa, P_ac - P_line
    # m^3/s, 0.02 MPa cracking. 3x the reconstructed table (2.5e-4 at 1e5, 6.0e-4 at 5e5):
    # the 10 kN load step drives the piston at up to ~0.7 m/s (7e-4 m^3/s, more than the
    # pump's 2.5e-4), and the smaller valve cannot refill the expanding chamber, which then
    # falls to vapour pressure for ~2 ms. With this one the low side stays above 0.85 MPa.
    check_valve_flow: [0.0, 0.0, 7.5e-4, 1.8e-3]
    # Hydraulic jack, eqs. (6)-(8)
    piston_area: 1.0e-3              # m^2
    stroke: 0.1                      # m
    chamber1_volume: 1.0e-4          # m^3
    chamber2_volume: 1.0e-4          # m^3
    bulk_modulus: 7.0e8              # Pa
    jack_internal_leakage: 1.0e-14   # m^3/(s Pa)
    moving_mass: 20.0                # kg
    # Friction, eqs. (9)-(10)
    friction_model: stribeck_tanh
    coulomb_friction: 300.0          # N
    static_friction: 600.0           # N
    viscous_friction: 2000.0         # N s/m
    stribeck_velocity: 1.0e-3        # m/s, alpha, in the paper's range
    # beta leaves the paper's 0.001-0.01 m/s range on purpose: inside it tanh acts as a
    # viscous damper of F_s/beta below ~1 mm/s and the 0.075 mm/s ramp creeps smoothly,
    # so the stick-slip of Fig. 17 cannot appear. 1e-5 m/s restores it.
    tanh_velocity: 1.0e-5            # m/s, beta
    stick_velocity: 1.0e-6           # m/s, Karnopp stick band of eq. (9) (not in the paper)
    # Physical limits the paper leaves out (not in Table 1)
    vapour_pressure: 3.0e3           # Pa, absolute
    cavitation_pressure: 1.0e5       # Pa; below it the oil's bulk modulus falls to 0 at vapour pressure
    end_stop_stiffness: 1.0e8        # N/m
    end_stop_damping: 5.0e4          # N s/m, about 0.6 of critical with the moving mass
    relief_pressure: 2.8e+7          # Pa: line -> accumulator relief valves (28 MPa class)
    relief_flow_gain: 2.5e-10        # m^3/(s Pa): the pump's full flow at 1 MPa above it
    # Sensors between the plant's state and the measured topics (docs/sensors.md), each in its
    # signal's unit: noise (standard deviation), resolution (quantisation step), offset,
    # bandwidth (Hz, first-order lag), delay (ticks), range [low, high] (low = high: none).
    # All 0: ideal, the paper's results. config/sensors_realistic.yaml: a real drive's.
    sensor_seed: 0                   # seed of the sensors' noise (per actuator and sensor)
    position_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}      # piston position sensor (m)
    velocity_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}      # piston velocity sensor (m/s)
    motor_angle_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}   # motor angle sensor (rad)
    motor_speed_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}   # motor speed sensor (rad/s)
    p1_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}            # chamber 1 pressure sensor (Pa)
    p2_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}            # chamber 2 pressure sensor (Pa)
    p_acc_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}         # accumulator pressure sensor (Pa)
    current_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}       # winding current sensor (A)

eha_controller:
  ros__parameters:
    rate: 1000.0                     # Hz, the control period of the first tick
    position_limit: 0.045            # m: setpoints beyond +/- this are clamped (5 mm inside the end stops at 50 mm; must be inside them, eha_plant stroke/2)
    # A position command from the topic is shaped as a drive's command input (the scripted
    # setpoints are not): at most this rate and acceleration, braking to arrive at rest.
    command_rate_limit: 0.2          # m/s, 0 = off; the no-load rate is about 0.25 m/s
    command_accel_limit: 3.0         # m/s^2, 0 = off; the current limit allows about 2-4 m/s^2
    joint_prefix: ""                 # the plant's joint names carry this prefix (left_piston)
    # A scripted setpoint evaluated on the tick's stamp (lands on the same tick every run);
    # with kind "off" the controller follows /eha/position_command.
    setpoint: {kind: "off", start: 0.0, value: 0.0, offset: 0.0, slope: 0.0, amplitude: 0.0, frequency: 0.0}
    # Position PID of the step-and-load scenario (Fig. 14); the scenarios in
    # config/scenarios.yaml override gains where the paper's test differs.
    mode: fixed                      # fixed | gain_variable
    kp: 40000.0                      # V/m
    ki: 20000.0                      # V/(m s)
    kd: 600.0                        # V s/m
    derivative_filter_time: 2.0e-3   # s
    output_limit: 270.0              # V, the supply voltage (at most eha_plant supply_voltage)
    # Gain-variable PID, eq. (11): K_v = 1 + gain_k1 exp(-gain_t |xdot|) multiplies the
    # proportional term only (scaled_terms: p). Near standstill the larger P gain builds the
    # breakaway force from a smaller position error; at speed K_v -> 1 so the loop keeps the
    # stability margins of the base gains. Scaling I as well gave no real gain on the
    # ramp scenarios' PI (docs/model.md).
    gain_k1: 2.0                     # -, K_v = 3 at standstill (9, as Figs. 19/20 use on their PI, hunts on these stiff gains)
    gain_t: 1000.0                   # s/m, K_v - 1 halves at 0.7 mm/s
    scaled_terms: p
    # The velocity eq. (11) reads: the state's (the plant's velocity sensor), or "position":
    # the D term's filtered derivative of the measured position, as on a drive with a position
    # sensor only (config/sensors_realistic.yaml; docs/sensors.md).
    velocity_source: state
    # Holding a load (docs/model.md, "Holding a load"): a setpoint at rest hold_delay is held;
    # then eq. (11) keeps K_v = 1, and at standstill within hold_band the integral stands
    # still and the P term stays within hold_push. A piston breaking away from stiction slips
    # about F_s / k_h = 43 um (the oil spring charged to the static friction), so a loop that
    # pushes a stuck piston inside the band slips it past the setpoint and hunts.
    hold_band: 3.0e-5                # m, 0 = no hold logic (the paper's loop)
    hold_push: 0.25                  # V: 490 N against the stuck piston, under F_s = 600 N
    hold_speed: 1.0e-3               # m/s: standstill below the Stribeck velocity
    hold_delay: 0.05                 # s: a setpoint unchanged this long is at rest

eha_load:
  ros__parameters:
    # External force F_ex (N): the paper's 10 kN step at 2.5 s. kind: off | step | ramp | sine
    profile: {kind: step, start: 2.5, value: 1.0e+4, offset: 0.0, slope: 0.0, amplitude: 0.0, frequency: 0.0}
    rate: 1000.0                     # Hz: the plant's tick rate (lockstep), publishing rate (real time)
    lookahead: 0.05                  # s, lockstep: forces are announced this far ahead of /clock

eha_bag_recorder:
  ros__parameters:
    output: ""                       # bag folder; "" = eha_<date>_<time> in the working folder
    storage: mcap                    # mcap (the Jazzy default) | sqlite3
    compress: false                  # zstd chunks (MCAP) or messages (sqlite3)
    topics: [/eha/joint_states, /eha/chamber1_pressure, /eha/chamber2_pressure, /eha/accumulator_pressure, /eha/motor_current, /eha/position_command, /eha/voltage_command, /eha/external_force, /eha/applied_input, /eha/injected_faults, /clock, /diagnostics]

eha_bag_player:
  ros__parameters:
    bag: ""                          # bag folder to play
    rate: 1.0                        # timing scale on the wall clock (ignored with use_sim_time)
    clock: 0.0                       # Hz (wall): publish /clock from the bag's time (0 = off), like --clock; 0 with use_sim_time
    topics: []                       # topics to play; [] = all
    remap: []                        # ["/old:=/new", ...]
    start_offset: 0.0                # s of the bag to skip
    loop: false                      # ignored with use_sim_time
    wait_for_subscribers: 0          # start playing once each played topic has this many subscribers
