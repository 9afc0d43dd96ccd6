"""The names of the contract's topics (the types, QoS and conversions are in contract.py).
Plain strings, no ROS: the bag readers and the tools use them without rclpy."""

JOINT_STATES = "/eha/joint_states"
CHAMBER1_PRESSURE = "/eha/chamber1_pressure"
CHAMBER2_PRESSURE = "/eha/chamber2_pressure"
ACCUMULATOR_PRESSURE = "/eha/accumulator_pressure"
MOTOR_CURRENT = "/eha/motor_current"
POSITION_COMMAND = "/eha/position_command"
VOLTAGE_COMMAND = "/eha/voltage_command"
EXTERNAL_FORCE = "/eha/external_force"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
RECORDED = "/eha/recorded"

# The plant's state topics; the stamped topics with one message per lockstep tick (a recorder
# says which ticks it holds of these); the topics of many publishers (no sequence to follow).
STATE_TOPICS = (JOINT_STATES, CHAMBER1_PRESSURE, CHAMBER2_PRESSURE, ACCUMULATOR_PRESSURE,
                MOTOR_CURRENT)
TICK_TOPICS = (JOINT_STATES, CHAMBER1_PRESSURE, CHAMBER2_PRESSURE, ACCUMULATOR_PRESSURE,
               VOLTAGE_COMMAND)
SHARED_TOPICS = (DIAGNOSTICS,)
