"""A node that records the plant's state topics into a Trajectory (tests and `eha ros`).

It is a recorder of the lockstep handshake (receipt.py): it says which ticks it holds, so a
lockstep plant waits for it rather than overrun it."""

from __future__ import annotations

import time

from rclpy.node import Node

from eha_msgs_py import contract
from eha_msgs_py.diagnostics import LEVEL_NAMES
from eha_msgs_py.dropouts import Silences, faults_of
from eha_msgs_py.receipt import GONE_NS, Receipt
from eha_sim.bags.reference import columns
from eha_sim.experiments.closed_loop import Trajectory


class StateProbe(Node):
    """Keeps every /eha/joint_states and pressure sample, by stamp (a repeat overwrites)."""

    def __init__(self, name: str = "eha_probe", *, pressures: bool = True, voltage: bool = True,
                 joints: tuple[str, str] = contract.JOINTS, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.joints = joints
        self.samples: dict[int, dict[str, float]] = {}
        self.refused = 0  # joint states that are not the plant's
        self.first_wall: float | None = None  # perf_counter at the first and latest state
        self.last_wall: float | None = None
        self._js = contract.subscription(self, contract.JOINT_STATES, self._on_js, contract.QOS_KEEP,
                                         raw=True)
        topics = [contract.JOINT_STATES]
        for topic, key in ((contract.CHAMBER1_PRESSURE, "p1"), (contract.CHAMBER2_PRESSURE, "p2"),
                           (contract.ACCUMULATOR_PRESSURE, "p_acc")) if pressures else ():
            contract.subscription(
                self, topic,
                lambda m, k=key, t=topic: self._put(t, contract.time_ns(m.header.stamp), m.fluid_pressure, k),
                contract.QOS_KEEP)
            topics.append(topic)
        if voltage:
            contract.subscription(
                self, contract.VOLTAGE_COMMAND,
                lambda d: self._put(contract.VOLTAGE_COMMAND, *contract.voltage_of(d, joints), "voltage"),
                contract.QOS_KEEP, raw=True)
            topics.append(contract.VOLTAGE_COMMAND)
        self.silences = Silences()  # what the plant does not send for a dropout: not waited for
        self.receipt = Receipt(topics, self.silences)
        contract.subscription(self, contract.INJECTED_FAULTS,
                              lambda m: self.silences.truth(*faults_of(m)), contract.QOS_LATCHED)
        self._receipts = contract.publisher(self, contract.RECORDED)
        self._sent, self._since = -1, 0
        self.create_timer(0.25, self._send_receipt)
        self.recorders: dict[str, int] = {}  # what the other recorders hold (their receipts)
        contract.subscription(self, contract.RECORDED, self._on_receipt)
        self.wanted = {"position"} | ({"p_acc"} if pressures else set()) | (
            {"voltage"} if voltage else set())

    def unsent(self, ns: int) -> bool:
        """The state stamped ns cannot be complete: a dropout left out a topic it wants."""
        return any(self.silences.silent(t, ns) for t in (
            contract.JOINT_STATES, *[contract.ACCUMULATOR_PRESSURE] * ("p_acc" in self.wanted),
            *[contract.VOLTAGE_COMMAND] * ("voltage" in self.wanted)))

    def complete(self, ns: int) -> bool:
        """All wanted samples of the state stamped ns have arrived."""
        return self.wanted <= set(self.samples.get(ns, {}))

    def _on_receipt(self, msg) -> None:
        if msg.source != self.get_fully_qualified_name():
            self.recorders[msg.source] = contract.time_ns(msg.time_ref)

    def recorders_hold(self, ns: int) -> bool:
        """Some other recorder is in the handshake and every one holds the tick stamped ns."""
        return bool(self.recorders) and all(held > ns for held in self.recorders.values())

    def _put(self, topic: str, ns: int, value: float, key: str) -> None:
        self.samples.setdefault(ns, {})[key] = value
        self.receipt.hold(topic, ns)

    def _send_receipt(self, final: bool = False) -> None:
        """What it holds, on /eha/recorded (a first one once matched with the plant)."""
        holds = GONE_NS if final else self.receipt.holds_before()
        if holds or self._js.get_publisher_count():
            self._receipts.publish(contract.receipt_message(self.get_fully_qualified_name(), holds))
            self._sent, self._since = holds, 0

    def destroy_node(self) -> None:
        self._send_receipt(final=True)
        super().destroy_node()

    def _on_js(self, data: bytes) -> None:
        self.last_wall = time.perf_counter()
        if self.first_wall is None:
            self.first_wall = self.last_wall
        try:
            ns, x, v = contract.piston_measurement(data, self.joints)
            angle, speed = contract.motor_measurement(data, self.joints)
        except (contract.MessageError, ValueError):  # not the plant's (a stray message)
            self.refused += 1
            return
        self.samples.setdefault(ns, {}).update(position=x, velocity=v, motor_angle=angle,
                                               motor_speed=speed)
        self.receipt.hold(contract.JOINT_STATES, ns)
        self._since += 1
        if self._since >= 10:
            self._send_receipt()

    def trajectory(self) -> Trajectory:
        """The complete samples (see `complete`) in stamp order as a Trajectory, with the
        columns every one of them has or did not get for a sensor dropout (NaN there)."""
        keys = sorted(k for k in self.samples if self.wanted <= set(self.samples[k]))
        return Trajectory(columns(self.samples, keys, self.silences))


class DiagnosticsProbe(Node):
    """Keeps the latest values of each /diagnostics status, by status name."""

    def __init__(self, name: str = "eha_diagnostics_probe", **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.status: dict[str, dict[str, str]] = {}
        contract.subscription(self, contract.DIAGNOSTICS, self._on_diag, contract.QOS_KEEP)

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            self.status[st.name] = {kv.key: kv.value for kv in st.values}
            self.status[st.name].update(level=LEVEL_NAMES.get(st.level, str(st.level)),
                                        message=st.message)

    def silent(self, name: str) -> bool:
        """Whether the status `name` (`eha_controller: status`) says an input of its node is
        silent with a publisher there (`eha_msgs_py.silence`): a node cut off by the
        middleware, to be started again (docs/nodes.md)."""
        return self.status.get(name, {}).get("silent_inputs", "none") != "none"
