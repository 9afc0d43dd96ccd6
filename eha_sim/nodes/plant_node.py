"""ROS 2 node `eha_plant`: the EHA model on topics, in lockstep or in real time.

The node holds what both clock modes share: the parameters, the model, the topics, the
checks of the inputs, the step (retried in parts when the integrator fails) and
/diagnostics. How time advances is the mode's (plant_modes.py): in lockstep the plant owns
simulated time and steps when the handshake allows it (lockstep.py); in real time a thread
steps it every 1/rate s of wall time (realtime.py).

The pressure and current topics are published only while somebody subscribes (checked with
the republish timer), which keeps the per-tick message count low.
"""

from __future__ import annotations

import math
import sys
import time

from rclpy.node import Node

from eha_msgs_py import cdr, contract
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import WarnOnce, declare_section, refuse_changes, split
from eha_msgs_py.receipt import RecorderTable
from eha_sim.model import EhaParams, initial_state, pack
from eha_sim.model.params import PLANT_NODE_KEYS, PLANT_NODE_RULES, default_section
from eha_sim.model.rules import check_rules
from eha_sim.nodes.plant_modes import LockstepMode, RealtimeMode
from eha_sim.solvers import IntegrationError, make_plant

RETRY_SPLIT = 10  # a tick the integrator fails is retried in this many parts
# Conditions reported as WARN on /diagnostics (the others are normal operation).
WARN_CONDITIONS = {"end_stop", "cavitation", "relief_open"}


class PlantNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_plant", **kwargs)
        self.warn_once = WarnOnce(self.get_logger())
        values, self.unknown_parameters = declare_section(self, default_section("eha_plant"))
        node_values, model_values = split(values, PLANT_NODE_KEYS)
        self.cfg = check_rules(node_values, PLANT_NODE_RULES)
        self.params = EhaParams.from_dict(model_values)
        y0 = initial_state(pack(self.params)[0], self.cfg["initial_position"])
        self.plant = make_plant(self.cfg["model"], self.params, y0)
        self.dt = 1.0 / self.cfg["rate"]
        refuse_changes(self)
        lockstep = self.cfg["clock_mode"] == "lockstep"

        self._pubs = [contract.publisher(self, t) for t in contract.STATE_TOPICS]
        self._clock_pub = contract.publisher(self, contract.CLOCK) if lockstep else None
        contract.subscription(self, contract.VOLTAGE_COMMAND, self._on_voltage, raw=True)
        contract.subscription(self, contract.EXTERNAL_FORCE, self._on_force)
        self.recorders = RecorderTable(self.cfg["recorder_timeout"])
        self.voltage = 0.0
        self.force = 0.0
        self.counts = {"voltage": 0, "force": 0, "rejected": 0, "clamped": 0, "stale": 0,
                       "overruns": 0, "retried_ticks": 0}
        self.stopped = self.failed = False
        self._optional = [True] * 4  # the pressure and current topics have subscribers
        self.last_command = self.t_start = time.monotonic()
        self.watchdog = False  # real time: no voltage command for longer than command_timeout
        self.mode = LockstepMode(self) if lockstep else RealtimeMode(self)
        publish_status(self, self.status, self.mode.stamp)
        self.check_subscribers()
        self.mode.start()

    @property
    def tick(self) -> int:
        """Ticks stepped since the start."""
        return self.mode.tick

    # --- inputs ---------------------------------------------------------------------

    def _on_voltage(self, data: bytes) -> None:
        try:
            t_ns, u = contract.voltage_of(data)
        except contract.MessageError as exc:
            self.counts["rejected"] += 1
            self.warn_once("voltage", f"voltage command refused: {exc}")
            return
        if not self.mode.takes_voltage(t_ns):
            self.counts["stale"] += 1
            return
        self.counts["voltage"] += 1
        self.voltage = u
        self.last_command = time.monotonic()
        if self.watchdog:
            self.watchdog = False
            self.get_logger().info("voltage commands are back: watchdog released")
        self.mode.try_step()

    def _on_force(self, msg) -> None:
        f = msg.wrench.force.x
        if not math.isfinite(f):
            self.counts["rejected"] += 1
            self.warn_once("force", f"non-finite external force refused: {f!r}")
            return
        self.counts["force"] += 1
        limit = self.cfg["max_external_force"]
        if abs(f) > limit:
            self.counts["clamped"] += 1
            self.warn_once("force_clamp", f"external force {f!r} N clamped to +/-{limit} N")
            f = math.copysign(limit, f)
        self.mode.force(contract.time_ns(msg.header.stamp), f)

    # --- stepping and publishing ----------------------------------------------------

    def step(self, voltage: float | None = None) -> bool:
        """One tick; if the integrator fails, the tick again in RETRY_SPLIT parts, and only if
        that fails too the plant stops (state kept, ERROR on /diagnostics)."""
        u = self.voltage if voltage is None else voltage
        try:
            self.plant.step(self.dt, u, self.force)
        except IntegrationError as exc:
            self.counts["retried_ticks"] += 1
            self.warn_once("retry", f"{exc}; retrying the tick in {RETRY_SPLIT} parts")
            try:
                for _ in range(RETRY_SPLIT):
                    self.plant.step(self.dt / RETRY_SPLIT, u, self.force)
            except IntegrationError as exc2:
                self.stopped = self.failed = True
                self.get_logger().error(f"plant stopped: {exc2}")
                return False
        self.mode.stepped()
        stop = self.cfg["stop_time"]
        if stop > 0 and self.tick * self.dt >= stop - 1e-9:
            self.stopped = True
            wall = time.monotonic() - self.t_start
            holds, longest = self.mode.holds()
            self.get_logger().info(f"stop_time {stop} s reached after {self.tick} ticks in "
                                   f"{wall:.3f} s wall (real-time factor {stop / wall:.2f}); "
                                   f"held back by recorders {holds} times, longest {longest:.3f} s")
        return True

    def publish_state(self, stamp_ns: int, clock: bool = False, current: bool = True) -> None:
        """The state topics (and /clock in lockstep); a tick sent again leaves out the
        (unstamped) current, which a reader could not tell from the next tick's."""
        s = self.plant.state
        # the controller's input first: it is the critical path of the lockstep loop
        self._pubs[0].publish(contract.joint_state_message(s, stamp_ns, self.params.piston_area,
                                                           self.params.torque_constant))
        if clock:
            self._clock_pub.publish(cdr.clock(stamp_ns))
        wanted = self._optional if current else self._optional[:3] + [False]
        for pub, msg in zip(self._pubs[1:], contract.optional_messages(s, stamp_ns, wanted),
                            strict=True):
            if msg is not None:
                pub.publish(msg)

    def check_subscribers(self) -> None:
        self._optional = [pub.get_subscription_count() > 0 for pub in self._pubs[1:]]

    def state_subscribers(self) -> int:
        """Subscribers of /eha/joint_states matched by its publisher."""
        return self._pubs[0].get_subscription_count()

    def unmatched_subscribers(self) -> int:
        """Subscribers of the state topics the graph knows and the publishers have not matched
        yet (a message sent now does not reach them)."""
        return sum(max(0, self.count_subscribers(pub.topic_name) - pub.get_subscription_count())
                   for pub in self._pubs)

    # --- diagnostics ----------------------------------------------------------------

    def status(self) -> Status:
        conditions = sorted(self.plant.conditions)
        level, message = OK, "running" if not self.stopped else "stopped at stop_time"
        warn = sorted(WARN_CONDITIONS & set(conditions))
        if warn or self.counts["rejected"] or self.mode.late():
            level, message = WARN, "running; " + (", ".join(warn) or "inputs rejected or late ticks")
        waits = self.mode.waiting()
        if waits is not None:
            level, message = ERROR, f"waiting for {', '.join(waits) or 'progress'}: simulated time stops"
        if self.recorders.dropped:
            at = ", ".join(f"{n} at {t * 1e-9:.3f} s" for n, t in self.recorders.dropped.items())
            level, message = ERROR, f"recorder(s) dropped from the handshake, missing ticks: {at}"
        if self.watchdog:
            level, message = ERROR, "watchdog: no voltage command; safe state (0 V, motor braked)"
        if self.failed:
            level, message = ERROR, "stopped: integration failed"
        values = {"clock_mode": self.cfg["clock_mode"], "sim_time_s": f"{self.plant.time:.6f}",
                  "watchdog": "active" if self.watchdog else "ok",
                  "ticks": self.tick, "conditions": ",".join(conditions) or "none",
                  "recorders": ",".join(sorted(self.recorders.holds)) or "none",
                  "dropped_recorders": ",".join(sorted(self.recorders.dropped)) or "none",
                  "unknown_parameters": ",".join(self.unknown_parameters) or "none",
                  **{f"{k}_count": v for k, v in self.counts.items()},
                  "recorder_holds_count": self.mode.holds()[0], **self.mode.values()}
        return level, message, values

    def destroy_node(self) -> None:
        self.mode.stop()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
