"""Sensor dropouts on the topics: what a plant does not send while a sensor gives nothing.

A sensor that drops out sends no message, as a transducer whose frame stops arriving on its
bus: its pressure or current topic skips those ticks; /eha/joint_states leaves out a joint
whose position or velocity dropped (the piston or the motor: a JointState may carry a subset of
joints), and all efforts where a pressure or the current one comes from dropped (a JointState
has efforts for all its joints or none); with both
joints out the tick has no joint state, and with the piston out the controller has nothing to
answer (no voltage command: the plant holds the last one). Recorders, bag readers and probes
take the ground truth of /eha/injected_faults to tell these silences from losses (`Silences`).
No rclpy here: the bag readers use it too.
"""

from __future__ import annotations

import math

from .topics import (
    ACCUMULATOR_PRESSURE,
    CHAMBER1_PRESSURE,
    CHAMBER2_PRESSURE,
    JOINT_STATES,
    MOTOR_CURRENT,
    VOLTAGE_COMMAND,
)

# the measured signals (eha_sim.model.sensors.CHANNELS: a test keeps them equal)
CHANNELS = ("position", "velocity", "motor_angle", "motor_speed", "p1", "p2", "p_acc", "current")
FRAMES = {"piston": ("position", "velocity"), "motor": ("motor_angle", "motor_speed")}
EFFORT_SOURCES = ("p1", "p2", "current")  # piston A (P1 - P2), motor K_i i
# the topics that carry one signal each, in the order of the plant's state topics
TOPIC_CHANNEL = {CHAMBER1_PRESSURE: "p1", CHAMBER2_PRESSURE: "p2", ACCUMULATOR_PRESSURE: "p_acc",
                 MOTOR_CURRENT: "current"}
SUFFIX = "_dropout"


def frames_out(dropped) -> tuple[bool, bool]:
    """(piston out, motor out) of /eha/joint_states with these channels dropped."""
    return tuple(any(c in dropped for c in chans) for chans in FRAMES.values())


def unsent_values(dropped) -> set[str]:
    """The values a tick with these channels dropped does not carry: the channels, the other
    value of a joint left out, and `voltage` (no command answers a state without the piston)."""
    out = set(dropped)
    for out_, chans in zip(frames_out(dropped), FRAMES.values(), strict=True):
        if out_:
            out.update(chans)
    if frames_out(dropped)[0]:
        out.add("voltage")
    return out


def silent_topics(dropped) -> set[str]:
    """The contract topics a tick with these channels dropped does not send."""
    out = {t for t, c in TOPIC_CHANNEL.items() if c in dropped}
    piston, motor = frames_out(dropped)
    if piston:
        out.add(VOLTAGE_COMMAND)
        if motor:
            out.add(JOINT_STATES)
    return out


def faults_of(msg) -> tuple[int, list[tuple[str, dict[str, float]]]]:
    """(stamp ns, [(fault name, its values)]) of a ground-truth DiagnosticArray (an rclpy or a
    rosbags message: contract.faults_message writes them)."""
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    return stamp, [(st.name, {kv.key: v for kv in st.values if kv.key in _TIMES
                              and (v := _number(kv.value)) is not None}) for st in msg.status]


_TIMES = ("size", "start", "ramp", "end", "clock_offset")


def _number(text: str) -> float | None:
    """A value of the truth, None if it is not a number (a stray message: ignored)."""
    try:
        return float(text)
    except ValueError:
        return None


class Silences:
    """When each channel was dropped out, from the ground-truth messages in stamp order: a
    truth replaces the one before from its stamp on (the tick it acts from). Written by one
    thread, read by others: a truth swaps in a new table whole."""

    def __init__(self) -> None:
        self.spans: dict[str, list[tuple[float, float]]] = {}  # channel -> [(from, to) ns]
        self._open: list[tuple[str, int]] = []  # (channel, index) of spans the next truth cuts

    def truth(self, stamp_ns: int, faults) -> None:
        """One ground truth: (fault name, {"size", "start", "ramp", "end": s}) pairs."""
        spans = {c: list(v) for c, v in self.spans.items()}
        for channel, i in self._open:
            a, b = spans[channel][i]
            spans[channel][i] = (a, min(b, max(a, stamp_ns)))
        self._open = []
        for name, values in faults:
            channel = name[:-len(SUFFIX)]
            if not name.endswith(SUFFIX) or channel not in CHANNELS or values.get("size") != 1.0:
                continue
            offset = values.get("clock_offset", 0.0)  # real time: the stamp of t = 0
            start = (values.get("start", 0.0) + values.get("ramp", 0.0) + offset) * 1e9
            end = (values.get("end", math.inf) + offset) * 1e9
            spans.setdefault(channel, []).append((max(start, stamp_ns) - 1, end - 1))  # 1 ns:
            self._open.append((channel, len(spans[channel]) - 1))  # the model's tolerance
        self.spans = spans

    def dropped(self, t_ns: float, spans=None) -> set[str]:
        """The channels dropped out at t_ns."""
        spans = self.spans if spans is None else spans
        return {c for c, sp in spans.items() if any(a <= t_ns < b for a, b in sp)}

    def silent(self, topic: str, t_ns: float, spans=None) -> bool:
        """Whether the plant sent nothing on `topic` (a contract name) at t_ns for a dropout."""
        spans = self.spans if spans is None else spans
        return bool(spans) and topic in silent_topics(self.dropped(t_ns, spans))

    def silent_until(self, topic: str, t_ns: float) -> float:
        """The end (ns, inf: for good) of the silence of `topic` at t_ns; t_ns if none."""
        spans, end = self.spans, t_ns
        while self.silent(topic, end, spans):
            end = min(b for sp in spans.values() for a, b in sp if a <= end < b)
        return end
