"""The topic contract of the EHA nodes: names, message types, units, QoS and conversions.

Every node imports its topics from here (the names from topics.py); the README's table is this
one (tests/unit/test_docs.py keeps them equal).
Only common_interfaces types are used, so rqt, PlotJuggler and Foxglove show them as they are.

| topic | type | from -> to | content (SI) |
|---|---|---|---|
| /eha/joint_states | sensor_msgs/JointState | plant -> any | joints `piston` (`joint_prefix` first; position m, velocity m/s, effort = hydraulic force A (P1 - P2) N) and `motor` (angle rad, speed rad/s, torque K_i i N m) |
| /eha/chamber1_pressure, /eha/chamber2_pressure, /eha/accumulator_pressure | sensor_msgs/FluidPressure | plant -> any | absolute pressure, Pa |
| /eha/motor_current | std_msgs/Float64 | plant -> any | winding current, A |
| /eha/position_command | std_msgs/Float64 | any -> controller | piston position setpoint, m |
| /eha/voltage_command | sensor_msgs/JointState | controller -> plant | joint `motor`, effort = winding voltage command, V; stamped with the state it answers |
| /eha/external_force | geometry_msgs/WrenchStamped | load -> plant | force.x = F_ex of eq. (8), N; positive pushes the piston towards -x |
| /eha/applied_input | sensor_msgs/JointState | plant -> any | real time: the inputs a tick applied, stamped with the tick they held from: `motor` effort = voltage, V; `piston` effort = force, N |
| /clock | rosgraph_msgs/Clock | plant -> all | simulated time (lockstep mode) |
| /diagnostics | diagnostic_msgs/DiagnosticArray | every node | about 1 Hz |
| /eha/injected_faults | diagnostic_msgs/DiagnosticArray | plant -> any | ground truth: a status per injected fault; latched |
| /eha/recorded | sensor_msgs/TimeReference | recorders -> plant | lockstep receipt: every tick stamped before time_ref is recorded, source = the recorder (receipt.py) |

All topics are reliable with a history of 100: a best-effort subscriber (rqt, a sensor-data
QoS) still connects. Recorders hold the lockstep loop back by their receipts (receipt.py), so
no history overflows while one stalls.
"""

from __future__ import annotations

import math
from typing import Protocol

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState, TimeReference
from std_msgs.msg import Float64

from eha_sim.errors import MessageError

from . import cdr, dropouts
from .topics import (  # noqa: F401 - the topic names are part of the contract
    ACCUMULATOR_PRESSURE,
    APPLIED_INPUT,
    CHAMBER1_PRESSURE,
    CHAMBER2_PRESSURE,
    CLOCK,
    DIAGNOSTICS,
    EXTERNAL_FORCE,
    INJECTED_FAULTS,
    JOINT_STATES,
    MOTOR_CURRENT,
    POSITION_COMMAND,
    RECORDED,
    SHARED_TOPICS,
    STATE_TOPICS,
    TICK_TOPICS,
    VOLTAGE_COMMAND,
    relative,
)

JOINTS = ("piston", "motor")  # each with the joint_prefix of its actuator (`left_piston`)
FRAME_ID = "eha"

TYPES = {
    JOINT_STATES: JointState,
    CHAMBER1_PRESSURE: FluidPressure,
    CHAMBER2_PRESSURE: FluidPressure,
    ACCUMULATOR_PRESSURE: FluidPressure,
    MOTOR_CURRENT: Float64,
    POSITION_COMMAND: Float64,
    VOLTAGE_COMMAND: JointState,
    EXTERNAL_FORCE: WrenchStamped,
    APPLIED_INPUT: JointState,
    CLOCK: Clock,
    DIAGNOSTICS: DiagnosticArray,
    INJECTED_FAULTS: DiagnosticArray,
}
RECEIPT_TYPE = TimeReference
_ALL_TYPES = {**TYPES, RECORDED: RECEIPT_TYPE}  # the receipts are not recorded

# Commands travel in JointState as topic-based ros2_control hardware interfaces carry them;
# the stamp says which state a command answers (the lockstep handshake).

# A history of 100 ticks: a subscriber (a recorder) that falls behind for up to 0.1 s of a
# 1 kHz stream still gets every sample.
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
# A real-time loop's intake (the plant's of commands; the controller's of states on the wall
# clock): the newest only. A backlog (an executor behind after a stall or under load) would
# be worked through in turn, each one late: the loop closed over that delay (up to 100 ticks,
# 0.1 s, with a history of 100) goes unstable. In lockstep one tick is outstanding anyway.
QOS_LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Subscribers that keep everything (recorder, probes): ~1 s of a 1 kHz stream waits in the
# reader's history through a stall (real time; in lockstep the receipts bound the lag).
QOS_KEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


# The ground truth of the injected faults changes seldom: the last one waits for a late joiner.
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reader_qos(topic: str) -> QoSProfile:
    """What a subscriber that keeps everything (a recorder) reads `topic` with."""
    return QOS_LATCHED if topic == INJECTED_FAULTS else QOS_KEEP


def publisher(node, topic: str, qos: QoSProfile = QOS, actuator: str = ""):
    """A publisher of a contract topic, with the topic's type, in the node's namespace (and
    under `actuator`: topics.relative)."""
    return node.create_publisher(_ALL_TYPES[topic], relative(topic, actuator), qos)


def subscription(node, topic: str, callback, qos: QoSProfile = QOS, raw: bool = False,
                 actuator: str = ""):
    """A subscription to a contract topic, with the topic's type, in the node's namespace
    (raw: the callback gets the serialized message)."""
    return node.create_subscription(_ALL_TYPES[topic], relative(topic, actuator),
                                    callback, qos, raw=raw)


class PlantStateLike(Protocol):
    """What the state topics carry of a plant state (SI, pressures absolute);
    eha_sim.solvers.PlantState is one."""

    position: float
    velocity: float
    motor_angle: float
    motor_speed: float
    current: float
    p1: float
    p2: float
    p_acc: float



def to_stamp(t: float) -> Time:
    """Simulated time in s -> builtin_interfaces/Time (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> ns (cdr.stamp_ns reads it from a serialized message)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def joint_names(prefix: str = "") -> tuple[str, str]:
    """The (piston, motor) joint names of an actuator whose joints carry `prefix`."""
    return tuple(prefix + j for j in JOINTS)


def joint_state_message(s: PlantStateLike, stamp_ns: int, area: float, torque_constant: float,
                        joints: tuple[str, str] = JOINTS, dropped=()) -> bytes | None:
    """/eha/joint_states of a plant state (serialized): piston and motor joints, without
    what the sensors dropped (dropouts.py); None when both joints dropped out."""
    if not dropped:
        return cdr.joint_state(stamp_ns, (s.position, s.motor_angle), (s.velocity, s.motor_speed),
                               (area * (s.p1 - s.p2), torque_constant * s.current), joints, FRAME_ID)
    keep = [not out for out in dropouts.frames_out(dropped)]
    if not any(keep):
        return None
    pick = lambda pair: [v for v, k in zip(pair, keep, strict=True) if k]  # noqa: E731
    effort = () if any(c in dropped for c in dropouts.EFFORT_SOURCES) else pick(
        (area * (s.p1 - s.p2), torque_constant * s.current))
    return cdr.joint_state(stamp_ns, pick((s.position, s.motor_angle)),
                           pick((s.velocity, s.motor_speed)), effort, pick(joints), FRAME_ID)


def optional_messages(s: PlantStateLike, stamp_ns: int, wanted, dropped=()) -> list:
    """P1, P2, P_ac (FluidPressure) and the current (Float64), serialized; None where not
    wanted or dropped out."""
    if dropped:
        wanted = [w and c not in dropped for w, c in zip(wanted, dropouts.TOPIC_CHANNEL.values(),
                                                           strict=True)]
    out = [cdr.fluid_pressure(stamp_ns, p, FRAME_ID) if w else None
           for p, w in zip((s.p1, s.p2, s.p_acc), wanted[:3], strict=True)]
    out.append(cdr.float64(s.current) if wanted[3] else None)
    return out


def _joint_state(data) -> tuple[int, list[str], tuple, tuple, tuple]:
    try:
        return cdr.read_joint_state(data)
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None


def piston_measurement(data, joints: tuple[str, str] = JOINTS) -> tuple[int, float, float]:
    """(stamp ns, position m, velocity m/s) of the piston from a serialized JointState: NaN,
    NaN where the plant's sensors dropped the piston (a state with only this actuator's motor,
    dropouts.py) or where a position is NaN (REP 117: no valid measurement); MessageError if
    unusable."""
    t, names, pos, vel, _ = _joint_state(data)
    if names == [joints[1]] and len(pos) == len(vel) == 1:
        return t, math.nan, math.nan
    try:
        i = names.index(joints[0])
        x, v = pos[i], vel[i]
    except (ValueError, IndexError):
        raise MessageError(f"joint_states without piston position and velocity (names {names}, "
                           f"{len(pos)} positions, {len(vel)} velocities)") from None
    if math.isnan(x):
        return t, x, math.nan
    if not (math.isfinite(x) and math.isfinite(v)):
        raise MessageError(f"non-finite piston state x={x!r}, v={v!r}")
    return t, x, v


def motor_measurement(data, joints: tuple[str, str] = JOINTS) -> tuple[float, float]:
    """(angle rad, speed rad/s) of the motor from a serialized JointState of the plant (NaN,
    NaN where its sensors dropped the motor)."""
    _, names, pos, vel, _ = _joint_state(data)
    if joints[1] not in names:
        return math.nan, math.nan
    i = names.index(joints[1])
    return pos[i], vel[i]


def voltage_message(voltage: float, stamp_ns: int, joints: tuple[str, str] = JOINTS) -> bytes:
    """The motor voltage command (V) answering the state stamped `stamp_ns`, serialized."""
    return cdr.joint_state(stamp_ns, (), (), (voltage,), joints[1:], FRAME_ID)


def applied_message(voltage: float, force: float, stamp_ns: int,
                    joints: tuple[str, str] = JOINTS) -> bytes:
    """The voltage (V) and external force (N) the plant applied from the tick `stamp_ns` on."""
    return cdr.joint_state(stamp_ns, (), (), (force, voltage), joints, FRAME_ID)


def voltage_of(data, joints: tuple[str, str] = JOINTS) -> tuple[int, float]:
    """(stamp ns, voltage V) of a serialized voltage command; MessageError if unusable."""
    t, names, _, _, effort = _joint_state(data)
    try:
        u = effort[names.index(joints[1])]
    except (ValueError, IndexError):
        raise MessageError(f"voltage command without a motor effort (names {names}, "
                           f"{len(effort)} efforts)") from None
    if not math.isfinite(u):
        raise MessageError(f"non-finite voltage command {u!r}")
    return t, u


def faults_message(stamp_ns: int, faults, offset_ns: int = 0) -> DiagnosticArray:
    """The injected faults (eha_sim.model.faults.Fault: name, size, start, ramp, end) as the
    ground truth: one status per fault, level WARN, its values as strings (no end: none); a
    real-time plant adds `clock_offset` (s), the stamp of simulated time 0, so that start +
    clock_offset is the start on the states' clock."""
    arr = DiagnosticArray()
    arr.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    arr.header.frame_id = FRAME_ID
    offset = [KeyValue(key="clock_offset", value=repr(offset_ns * 1e-9))] if offset_ns else []
    arr.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name=f.name, message=f.text(),
                                   hardware_id=FRAME_ID, values=[
                                       KeyValue(key=k, value=repr(float(getattr(f, k))))
                                       for k in ("size", "start", "ramp", "end")
                                       if math.isfinite(getattr(f, k))] + offset)
                  for f in faults]
    return arr


def force_message(force: float, stamp: Time) -> WrenchStamped:
    w = WrenchStamped()
    w.header.stamp = stamp
    w.header.frame_id = FRAME_ID
    w.wrench.force.x = float(force)
    return w


def receipt_message(source: str, holds_before_ns: int) -> TimeReference:
    """A recorder's receipt: it holds every tick stamped before `holds_before_ns`."""
    r = TimeReference()
    r.time_ref = Time(sec=holds_before_ns // 1_000_000_000, nanosec=holds_before_ns % 1_000_000_000)
    r.header.stamp = r.time_ref
    r.source = source
    return r
