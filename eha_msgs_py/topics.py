"""The names of the contract's topics (the types, QoS and conversions are in contract.py).
Plain strings, no ROS: the bag readers and the tools use them without rclpy.

The names below are what the topics resolve to in the root namespace. The nodes use the
`eha/...` ones relative (`relative()`), so a namespace (`--ros-args -r __ns:=/left`) moves
the whole contract of one actuator to `/left/eha/...`; /clock and /diagnostics stay global,
as ROS has them (one simulated clock, one diagnostics bus).
"""

JOINT_STATES = "/eha/joint_states"
CHAMBER1_PRESSURE = "/eha/chamber1_pressure"
CHAMBER2_PRESSURE = "/eha/chamber2_pressure"
ACCUMULATOR_PRESSURE = "/eha/accumulator_pressure"
MOTOR_CURRENT = "/eha/motor_current"
POSITION_COMMAND = "/eha/position_command"
VOLTAGE_COMMAND = "/eha/voltage_command"
EXTERNAL_FORCE = "/eha/external_force"
APPLIED_INPUT = "/eha/applied_input"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
RECORDED = "/eha/recorded"
INJECTED_FAULTS = "/eha/injected_faults"

# The plant's state topics; the stamped topics with one message per lockstep tick (a recorder
# says which ticks it holds of these); the topics of many publishers (no sequence to follow).
STATE_TOPICS = (JOINT_STATES, CHAMBER1_PRESSURE, CHAMBER2_PRESSURE, ACCUMULATOR_PRESSURE,
                MOTOR_CURRENT)
TICK_TOPICS = (JOINT_STATES, CHAMBER1_PRESSURE, CHAMBER2_PRESSURE, ACCUMULATOR_PRESSURE,
               VOLTAGE_COMMAND)
SHARED_TOPICS = (DIAGNOSTICS,)


def relative(topic: str, actuator: str = "") -> str:
    """The name a node uses for a contract topic: `eha/...` relative to its namespace (and
    under `actuator`, a sub-namespace, for an actuator hosted by a plant node); /clock and
    /diagnostics as they are."""
    if not topic.startswith("/eha/"):
        return topic
    return f"{actuator}/{topic[1:]}" if actuator else topic[1:]


def contract_name(resolved: str) -> str:
    """The contract topic of a resolved name (`/left/eha/joint_states` -> `/eha/joint_states`);
    the name itself when it is not one."""
    i = resolved.rfind("/eha/")
    return resolved[i:] if i >= 0 else resolved


def namespace_of(resolved: str) -> str:
    """The namespace part of a resolved contract topic (`/left/eha/x` -> `/left`, `/eha/x` ->
    ``)."""
    i = resolved.rfind("/eha/")
    return resolved[:i] if i >= 0 else ""
