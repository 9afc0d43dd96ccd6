# Typical sensors of a real EHA drive (docs/sensors.md gives each value's source or reasoning).
# Load it after the main file; the later file wins:
#   plant_node --ros-args --params-file config/eha.yaml --params-file config/sensors_realistic.yaml
# The controller then derives eq. (11)'s velocity from the measured position, as a drive
# with a position sensor only does.
eha_plant:
  ros__parameters:
    sensor_seed: 1
    # LVDT over the stroke, 16-bit conversion, demodulator of 500 Hz, one tick on the bus
    position_sensor: {noise: 2.0e-6, resolution: 1.5e-6, offset: 0.0, bandwidth: 500.0, delay: 1, low: -0.05, high: 0.05}
    # no piston velocity sensor on a real EHA: the controller does not read this channel
    velocity_sensor: {noise: 0.0, resolution: 0.0, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}
    # resolver, 12 bits per turn
    motor_angle_sensor: {noise: 0.0, resolution: 1.534e-3, offset: 0.0, bandwidth: 0.0, delay: 0, low: 0.0, high: 0.0}
    # the resolver's speed estimate: 12-bit angle differenced at 1 kHz, filtered at 300 Hz
    motor_speed_sensor: {noise: 0.5, resolution: 0.0, offset: 0.0, bandwidth: 300.0, delay: 0, low: 0.0, high: 0.0}
    # 35 MPa transducers: 0.25 % FS accuracy (this unit's offsets within it), 0.05 % FS noise,
    # 1.5 ms rise time (10-90 %, first order: 233 Hz), 12-bit conversion
    p1_sensor: {noise: 1.75e+4, resolution: 8.5e+3, offset: 5.0e+4, bandwidth: 233.0, delay: 0, low: 0.0, high: 3.5e+7}
    p2_sensor: {noise: 1.75e+4, resolution: 8.5e+3, offset: -4.0e+4, bandwidth: 233.0, delay: 0, low: 0.0, high: 3.5e+7}
    p_acc_sensor: {noise: 2.5e+3, resolution: 1.2e+3, offset: 0.0, bandwidth: 233.0, delay: 0, low: 0.0, high: 5.0e+6}
    # Hall current sensor of the drive, +/-100 A, 12 bits
    current_sensor: {noise: 0.3, resolution: 0.049, offset: 0.0, bandwidth: 0.0, delay: 0, low: -100.0, high: 100.0}

eha_controller:
  ros__parameters:
    velocity_source: position
