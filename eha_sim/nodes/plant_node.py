"""ROS 2 node `eha_plant`: the EHA model on topics, in lockstep or in real time.

Lockstep (clock_mode: lockstep): the plant owns simulated time. For tick k it publishes the
state stamped t_k (and /clock = t_k every clock_divider ticks: the nodes' ROS time needs no
more, and each /clock message costs every use_sim_time node a callback), then steps to
t_(k+1) when the handshake allows it (lockstep.py: the voltage command stamped t_k, the load
node's announcement, the recorders' receipts). Voltage commands for another tick are ignored.
A tick nobody answers within republish_period (wall) is published again, /clock included, so
late joiners catch up; a recorder silent for recorder_timeout is dropped from the handshake
and reported as ERROR. With start_subscribers > 0, tick 0 also waits for that many
subscribers of /eha/joint_states (for subscribers outside the handshake).

Real time (clock_mode: realtime): a thread steps the plant every 1/rate s of wall time
(realtime.py) with the latest commands, stamps with the wall clock and counts overruns; no
/clock.

The pressure and current topics are published only while somebody subscribes (checked with
the republish timer), which keeps the per-tick message count low.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from rclpy.node import Node

from eha_msgs_py import cdr, contract
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import WarnOnce, declare_section, refuse_changes, split
from eha_msgs_py.receipt import RecorderTable
from eha_msgs_py.start_gate import StartGate
from eha_sim.model import EhaParams, initial_state, pack
from eha_sim.model.params import PLANT_NODE_KEYS, PLANT_NODE_RULES, default_section
from eha_sim.model.rules import check_rules
from eha_sim.nodes.lockstep import FORCE_HORIZON_NS, Lockstep
from eha_sim.nodes.realtime import Ticker, realtime_priority
from eha_sim.solvers import IntegrationError, make_plant

RETRY_SPLIT = 10  # a tick the integrator fails is retried in this many parts
# Conditions reported as WARN on /diagnostics (the others are normal operation).
WARN_CONDITIONS = {"end_stop", "cavitation", "relief_open"}
INPUT_TOPICS = {"voltage": contract.VOLTAGE_COMMAND, "load": contract.EXTERNAL_FORCE}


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

        self._pubs = [contract.publisher(self, t) for t in
                      (contract.JOINT_STATES, contract.CHAMBER1_PRESSURE, contract.CHAMBER2_PRESSURE,
                       contract.ACCUMULATOR_PRESSURE, contract.MOTOR_CURRENT)]
        contract.subscription(self, contract.VOLTAGE_COMMAND, self._on_voltage, raw=True)
        contract.subscription(self, contract.EXTERNAL_FORCE, self._on_force)
        self.recorders = RecorderTable(self.cfg["recorder_timeout"])
        # lockstep: the handshake; real time: the tick timing
        self.lock = Lockstep(round(self.dt * 1e9), self.cfg["wait_for_load"], self.recorders,
                             self.cfg["discovery_time"]) if lockstep else None
        self.ticker = None if lockstep else Ticker(self.dt)

        self.voltage = 0.0
        self.force = 0.0
        self._ticks = 0  # real time: ticks stepped
        self.counts = {"voltage": 0, "force": 0, "rejected": 0, "clamped": 0, "stale": 0,
                       "overruns": 0, "retried_ticks": 0}
        self.stopped = self.failed = False
        self._optional = [True] * 4  # the pressure and current topics have subscribers
        self._last_progress = self._last_command = time.monotonic()
        self._t_start = time.monotonic()
        self.watchdog = False  # no voltage command for longer than command_timeout
        publish_status(self, self.status,
                       (lambda: contract.to_stamp(self.lock.tick_ns * 1e-9)) if lockstep else None)
        self._check_subscribers()
        if lockstep:
            self._clock_pub = contract.publisher(self, contract.CLOCK)
            self.create_subscription(contract.RECEIPT_TYPE, contract.RECORDED, self._on_receipt, contract.QOS)
            self.started = False
            # the count must hold from one republish timer call to the next
            self._gate = StartGate(0.5 * self.cfg["republish_period"])
            self.create_timer(self.cfg["republish_period"], self._republish)
            self._start_if_ready()
        else:
            self.create_timer(self.cfg["republish_period"], self._check_subscribers)
            self._rt_stop = threading.Event()
            self._rt_thread = threading.Thread(target=self._realtime_loop, daemon=True)
            self._rt_thread.start()

    @property
    def tick(self) -> int:
        """Ticks stepped since the start."""
        return self.lock.tick if self.lock else self._ticks

    # --- inputs ---------------------------------------------------------------------

    def _on_voltage(self, data: bytes) -> None:
        try:
            t_ns, u = contract.voltage_of(data)
        except contract.MessageError as exc:
            self.counts["rejected"] += 1
            self.warn_once("voltage", f"voltage command refused: {exc}")
            return
        if self.lock and not self.lock.voltage(t_ns):
            self.counts["stale"] += 1
            return
        self.counts["voltage"] += 1
        self.voltage = u
        self._last_command = time.monotonic()
        if self.watchdog:
            self.watchdog = False
            self.get_logger().info("voltage commands are back: watchdog released")
        self._try_step()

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
        if not self.lock:
            self.force = f
            return
        ns = contract.time_ns(msg.header.stamp)
        verdict = self.lock.force(ns, f)
        if verdict == "stale":
            self.counts["stale"] += 1
        elif verdict == "ahead":
            self.counts["rejected"] += 1
            self.warn_once("force_future", f"external force stamped {ns * 1e-9:.3f} s, more than "
                           f"{FORCE_HORIZON_NS * 1e-9} s ahead of the plant's tick, refused (a load "
                           "node without use_sim_time?)")
        else:
            self._try_step()

    def _on_receipt(self, msg) -> None:
        name, known = msg.source, msg.source in self.recorders.holds
        self.recorders.receipt(name, contract.time_ns(msg.time_ref))
        if not known and name in self.recorders.holds:
            self._check_subscribers()  # it may want the pressures
            self.get_logger().info(f"recorder {name} in the handshake")
        if self.started:
            self._try_step()
        else:
            self._start_if_ready()

    # --- lockstep -------------------------------------------------------------------

    def _try_step(self) -> None:
        if self.stopped or not self.lock or not self.lock.may_step(time.monotonic()):
            return
        self.force = self.lock.force_at_tick(self.force)
        rtf = self.cfg["real_time_factor"]
        if rtf > 0:  # pace: simulated time may not run ahead of rtf x wall time
            ahead = (self.tick + 1) * self.dt / rtf - (time.monotonic() - self._t_start)
            if ahead > 0:
                time.sleep(ahead)
        if not self._step():
            return
        self._last_progress = time.monotonic()
        self._publish_state(self.lock.tick_ns, clock=self.tick % self.cfg["clock_divider"] == 0)

    def _check_watchdog(self, now: float) -> None:
        """Real time: no command for command_timeout -> the safe state (0 V: the shorted
        winding brakes the motor). Lockstep: time stops instead (the plant waits)."""
        timeout = self.cfg["command_timeout"]
        if timeout and not self.watchdog and now - self._last_command > timeout:
            self.watchdog = True
            self.get_logger().error(
                f"no voltage command for {timeout} s: safe state (0 V, motor braked by its "
                "shorted winding) until commands return")

    def _step(self, voltage: float | None = None) -> bool:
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
        if self.lock:
            self.lock.stepped()
        else:
            self._ticks += 1
        stop = self.cfg["stop_time"]
        if stop > 0 and self.tick * self.dt >= stop - 1e-9:
            self.stopped = True
            wall = time.monotonic() - self._t_start
            holds, longest = (self.lock.holds, self.lock.longest_hold) if self.lock else (0, 0.0)
            self.get_logger().info(f"stop_time {stop} s reached after {self.tick} ticks in "
                                   f"{wall:.3f} s wall (real-time factor {stop / wall:.2f}); "
                                   f"held back by recorders {holds} times, longest {longest:.3f} s")
        return True

    def _publish_state(self, stamp_ns: int, clock: bool = False, current: bool = True) -> None:
        """The state topics; a tick sent again leaves out the (unstamped) current, which a
        reader could not tell from the next tick's."""
        s = self.plant.state
        # the controller's input first: it is the critical path of the lockstep loop
        self._pubs[0].publish(contract.joint_state_message(s, stamp_ns, self.params.piston_area,
                                                    self.params.torque_constant))
        if clock:
            self._clock_pub.publish(cdr.clock(stamp_ns))
        wanted = self._optional if current else self._optional[:3] + [False]
        for pub, msg in zip(self._pubs[1:], contract.optional_messages(s, stamp_ns, wanted), strict=True):
            if msg is not None:
                pub.publish(msg)

    def _check_subscribers(self) -> None:
        self._optional = [pub.get_subscription_count() > 0 for pub in self._pubs[1:]]

    def _start_if_ready(self) -> None:
        """Publish tick 0 once the handshake allows it (Lockstep.may_start: discovered, every
        recorder heard, every subscriber of the state topics matched) and
        start_subscribers subscribers are known (the graph knows a subscriber a little before
        its data path is matched, so that count must hold over one more republish period)."""
        left_out = self.lock.left_out
        unheard = self.count_publishers(contract.RECORDED) - len(self.recorders.holds)
        unmatched = sum(max(0, self.count_subscribers(pub.topic_name) - pub.get_subscription_count())
                        for pub in self._pubs)
        if not self.lock.may_start(time.monotonic() - self._t_start, unheard, unmatched):
            return
        if self.lock.left_out and not left_out:
            self.get_logger().error(f"{unheard} recorder(s) never said they were matched: "
                                    "starting without them")
        if unmatched:
            self.warn_once("unmatched", f"{unmatched} subscriber(s) of the state topics not "
                           "matched yet: they may miss tick 0")
        need = self.cfg["start_subscribers"]
        if self._gate.open(self._pubs[0].get_subscription_count() >= need) or need == 0:
            self._check_subscribers()
            self.get_logger().info("tick 0; recorders in the handshake: "
                                   f"{', '.join(sorted(self.recorders.holds)) or 'none'}")
            self.started = True
            self._last_progress = self._t_start = time.monotonic()
            self._publish_state(0, clock=True)

    def _missing(self) -> list[str]:
        """Lockstep: the input topics the current tick still waits for."""
        return [INPUT_TOPICS[name] for name in self.lock.missing()]

    def _republish(self) -> None:
        """Every republish_period: a tick that waits is sent again (without the current) for a
        node that joined late, except when it waits only for recorders that already hold
        ticks (they are behind, not missing it); those silent for recorder_timeout are
        dropped from the handshake."""
        self._check_subscribers()
        if not self.started:
            self._start_if_ready()
            return
        if self.stopped or time.monotonic() - self._last_progress <= self.cfg["republish_period"]:
            return
        missing = self._missing()
        if self.lock.waiting_on and not missing:
            for name in self.recorders.drop_silent(self.lock.waiting_on, self.lock.tick_ns):
                self.get_logger().error(
                    f"recorder {name} silent for {self.cfg['recorder_timeout']} s at tick "
                    f"{self.tick}: dropped from the handshake, its recording misses ticks from here")
            self._try_step()
            if not self.lock.fresh_waited():
                return
        elif missing:
            self.warn_once("waiting", f"tick {self.tick} waits for {missing} (start the "
                           "controller and the load node, or set wait_for_load:=false)")
        self._publish_state(self.lock.tick_ns, clock=True, current=False)

    # --- real time ------------------------------------------------------------------

    def _realtime_loop(self) -> None:
        try:
            self._realtime_ticks()
        except Exception as exc:  # the tick thread must not end silently
            self.stopped = self.failed = True
            self.get_logger().error(f"real-time loop stopped: {type(exc).__name__}: {exc}")

    def _realtime_ticks(self) -> None:
        # The executor's thread must hand the GIL back within a fraction of a tick (Python's
        # default switch interval is 5 ms).
        sys.setswitchinterval(5e-5)
        realtime_priority(threading.get_native_id())
        while not self._rt_stop.is_set() and not self.stopped:
            self.ticker.wait()
            self.counts["overruns"] = self.ticker.overruns
            self._check_watchdog(time.monotonic())
            if not self._step(0.0 if self.watchdog else self.voltage):
                break
            self._publish_state(self.get_clock().now().nanoseconds)

    # --- diagnostics ----------------------------------------------------------------

    def status(self) -> Status:
        conditions = sorted(self.plant.conditions)
        level, message = OK, "running" if not self.stopped else "stopped at stop_time"
        warn = sorted(WARN_CONDITIONS & set(conditions))
        if warn or self.counts["rejected"] or (self.ticker and self.ticker.stats()["overruns"]):
            level, message = WARN, "running; " + (", ".join(warn) or "inputs rejected or late ticks")
        if self.lock and self.started and not self.stopped and \
                time.monotonic() - self._last_progress > max(self.cfg["command_timeout"], 1.0):
            waits = self._missing() or [f"recorder {n}" for n in self.lock.waiting_on]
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
                  "recorder_holds_count": self.lock.holds if self.lock else 0}
        if self.ticker:
            values.update({f"period_{k}": v for k, v in self.ticker.stats().items()})
        return level, message, values

    def destroy_node(self) -> None:
        if not self.lock:
            self._rt_stop.set()
            self._rt_thread.join(timeout=1.0)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
