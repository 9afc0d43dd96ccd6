"""One actuator of the plant node: its model, its topics, the checks of its inputs, its step.

A plant node hosts one actuator in its own namespace (topics `eha/...`, joints
`<joint_prefix>piston` and `<joint_prefix>motor`), or several on one simulated clock
(`actuators:=[left, right]`: topics `left/eha/...`, joints `<joint_prefix>left_piston`, ...).
Each takes its own voltage commands and external force; the node steps them all each tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

from eha_msgs_py import contract, dropouts
from eha_sim.errors import FaultError, IntegrationError
from eha_sim.model.faults import FaultState
from eha_sim.model.sensors import true_values
from eha_sim.nodes.watchdog import Watchdog

RETRY_SPLIT = 10  # a tick the integrator fails is retried in this many parts


class Actuator:
    def __init__(self, node, index: int, name: str, plant, joints: tuple[str, str],
                 sensors, faults: list) -> None:
        self.node, self.index, self.name, self.plant, self.joints = node, index, name, plant, joints
        self.sensors = sensors
        try:
            self.faults: FaultState | None = FaultState(*plant.packed, sensors, faults)
        except ValueError as exc:  # the linear model
            if faults:
                raise FaultError(str(exc)) from None
            self.faults = None
        self.sample(0.0)
        self.voltage = 0.0
        self.voltage_ns: int | None = None  # the stamp of the command in force (the state it answers)
        self.force = 0.0
        self.watchdog = Watchdog(node.cfg["command_timeout"]
                                 if node.cfg["clock_mode"] == "realtime" else 0.0)
        self.counts = {"voltage": 0, "force": 0, "rejected": 0, "clamped": 0, "stale": 0,
                       "retried_ticks": 0, "other_clock": 0,
                       "late_command": 0}
        self.pubs = [contract.publisher(node, t, actuator=name) for t in contract.STATE_TOPICS]
        self.optional = [True] * 4  # the pressure and current topics have subscribers
        # real time: what each tick applied, always sent (its sequence numbers then say what a
        # late-joining recorder missed); in lockstep a tick waits for its command: the commands
        # are what the ticks apply
        self.applied_pub = contract.publisher(node, contract.APPLIED_INPUT, actuator=name) \
            if node.cfg["clock_mode"] == "realtime" else None
        self.applied: tuple[float, float] | None = None  # (V, N) of the last step, to send
        contract.subscription(node, contract.VOLTAGE_COMMAND, self._on_voltage,
                              qos=contract.QOS_LATEST, raw=True, actuator=name)
        contract.subscription(node, contract.EXTERNAL_FORCE, self._on_force, actuator=name)

    def topic(self, name: str) -> str:
        """The resolved name of one of this actuator's contract topics."""
        return self.node.resolve_topic_name(contract.relative(name, self.name))

    def _warn_once(self, key: str, text: str) -> None:
        self.node.warn_once(f"{self.name}:{key}", f"{self.name}: {text}" if self.name else text)

    # --- inputs ---------------------------------------------------------------------

    def _on_voltage(self, data: bytes) -> None:
        try:
            t_ns, u = contract.voltage_of(data, self.joints)
        except contract.MessageError as exc:
            self.counts["rejected"] += 1
            self._warn_once("voltage", f"voltage command refused: {exc}")
            return
        mode = self.node.mode
        if not mode.takes_voltage(t_ns, self.index):
            self.counts["stale"] += 1
            return
        self.counts["voltage"] += 1
        self.voltage, self.voltage_ns = u, t_ns
        self.watchdog.command(time.monotonic())
        mode.try_step()

    def _on_force(self, msg) -> None:
        f = msg.wrench.force.x
        if not math.isfinite(f):
            self.counts["rejected"] += 1
            self._warn_once("force", f"non-finite external force refused: {f!r}")
            return
        self.counts["force"] += 1
        limit = self.node.cfg["max_external_force"]
        if abs(f) > limit:
            self.counts["clamped"] += 1
            self._warn_once("force_clamp", f"external force {f!r} N clamped to +/-{limit} N")
            f = math.copysign(limit, f)
        self.node.mode.force(contract.time_ns(msg.header.stamp), f, self.index)

    # --- step and publish -----------------------------------------------------------

    def step(self, dt: float) -> str:
        """One tick with the command in force (0 V while the watchdog holds); if the integrator
        fails, the tick again in RETRY_SPLIT parts. Returns why it failed ('' if it did not)."""
        u = 0.0 if self.watchdog.active else self.voltage
        self.applied = (u, self.force)
        try:
            self.plant.step(dt, u, self.force)
        except IntegrationError as exc:
            self.counts["retried_ticks"] += 1
            self._warn_once("retry", f"{exc}; retrying the tick in {RETRY_SPLIT} parts")
            try:
                for _ in range(RETRY_SPLIT):
                    self.plant.step(dt / RETRY_SPLIT, u, self.force)
            except IntegrationError as exc2:
                return str(exc2)
        return ""

    def check_faults(self, faults: list) -> None:
        """FaultError if these faults cannot act on this actuator."""
        if self.faults is None and faults:
            raise FaultError("faults act on the nonlinear model; the linear one is fixed at "
                             "its operating point")
        if self.faults is not None:
            self.faults.check(faults)

    def set_faults(self, faults: list) -> None:
        if self.faults is not None:
            self.faults.set(faults)

    def sample(self, t: float) -> None:
        """The faults' effect at the tick's time t (s, its stamp: the headless loop's floats),
        then what the sensors measure of the state (once per tick: a tick sent again is the
        same measurement). What the sensors drop is not sent (dropouts.py); `dropped` says
        the piston went (the controller has nothing to answer)."""
        if self.faults is not None:
            self.faults.apply(t)
        s = self.plant.state  # after the faults: eq. (5) with a gas loss in effect
        self.lost: frozenset[str] = frozenset()
        self.dropped = False
        if self.sensors.ideal:
            self.measured = s
            return
        m = self.sensors.measure(true_values(s), t)
        self.lost = frozenset(c for c, v in m.items() if v is None)
        self.dropped = dropouts.frames_out(self.lost)[0]
        self.measured = replace(s, **{c: math.nan if v is None else v for c, v in m.items()})

    def publish_joint_state(self, stamp_ns: int, s) -> None:
        """The joint state of `s`, the plant's state (built once per tick: it costs)."""
        p = self.plant.params
        msg = contract.joint_state_message(s, stamp_ns, p.piston_area, p.torque_constant,
                                           self.joints, self.lost)
        if msg is not None:
            self.pubs[0].publish(msg)

    def publish_optional(self, stamp_ns: int, s, current: bool = True) -> None:
        wanted = self.optional if current else self.optional[:3] + [False]
        for pub, msg in zip(self.pubs[1:], contract.optional_messages(s, stamp_ns, wanted, self.lost),
                            strict=True):
            if msg is not None:
                pub.publish(msg)

    def publish_applied(self, stamp_ns: int) -> None:
        """What the last step applied, stamped with the tick it stepped from (once)."""
        if self.applied is not None and self.applied_pub is not None:
            self.applied_pub.publish(contract.applied_message(*self.applied, stamp_ns, self.joints))
        self.applied = None

    def check_subscribers(self, recording: bool = False) -> None:
        """Which optional topics to send: those with a subscriber, all of them while a
        recorder is in the handshake (its subscriptions reach the plant's side of discovery
        one by one, up to seconds apart: a tick not sent is lost to it)."""
        self.optional = [recording or pub.get_subscription_count() > 0 for pub in self.pubs[1:]]
