"""ROS 2 node `eha_plant`: the EHA model on topics, in lockstep or in real time.

Lockstep (clock_mode: lockstep): the plant owns simulated time. For tick k it publishes the
state stamped t_k (and /clock = t_k every clock_divider ticks: the nodes' ROS time needs no
more, and each /clock message costs every use_sim_time node a callback), then waits for the
voltage command stamped t_k and, with wait_for_load, until the load node's announcement
reaches t_k (a force message stamped t_j means "F from tick j on", see load_node); only then
does it step to t_(k+1). Voltage commands for another tick are ignored. A tick nobody answers
within republish_period (wall) is published again, /clock included, so late joiners catch up.
The pressure and current topics are published only while somebody subscribes (checked with
the republish timer), which keeps the per-tick message count low.

Recorders (the bag_recorder, the probe of `eha ros`) are in the handshake (see
eha_msgs_py/receipt.py): tick 0 comes discovery_time after the start (a node started before
the plant is known by then) and once every recorder known says it is matched; tick k only
while every recorder holds tick k - WINDOW. So a recorder that stalls makes simulated time
wait, and loses nothing; one silent for recorder_timeout is dropped from the handshake and
reported as ERROR. With start_subscribers > 0, tick 0 also waits for that many subscribers of
/eha/joint_states (for subscribers outside the handshake).

Real time (clock_mode: realtime): a thread steps the plant every 1/rate s of wall time with
the latest commands, stamps with the wall clock and counts overruns; no /clock.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time

import numpy as np
from rclpy.node import Node

from eha_msgs_py import cdr
from eha_msgs_py import contract as c
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import (
    check_rules,
    declare_section,
    integer,
    is_bool,
    number,
    refuse_changes,
    split,
    warn_once,
)
from eha_msgs_py.receipt import RecorderTable
from eha_msgs_py.start_gate import StartGate

from .linear_model import LinearEhaPlant
from .model import initial_state
from .params import PLANT_MODELS, PLANT_NODE_KEYS, EhaParams, pack
from .plant import EhaPlant, IntegrationError

CLOCK_MODES = ("lockstep", "realtime")
SPIN_S = 2e-4  # real time: busy-wait this long before each tick's deadline
PERIOD_WINDOW = 10_000  # real time: tick periods kept for the statistics
RT_PRIORITY = 50  # real time: SCHED_FIFO priority of the tick thread, where allowed
RETRY_SPLIT = 10  # a tick the integrator fails is retried in this many parts
FORCE_HORIZON_NS = 1_000_000_000  # lockstep: forces announced further ahead are refused
HELLO_S = 2.0  # lockstep: a recorder in the graph says it is matched within this, or is left out


_NODE_RULES = {
    "rate": (number(lambda x: x > 0), "> 0 Hz"),
    "clock_mode": (lambda x: x in CLOCK_MODES, f"one of {CLOCK_MODES}"),
    "real_time_factor": (number(lambda x: x >= 0), ">= 0"),
    "wait_for_load": (is_bool, "true or false"),
    "stop_time": (number(lambda x: x >= 0), ">= 0 s"),
    "model": (lambda x: x in PLANT_MODELS, f"one of {PLANT_MODELS}"),
    "initial_position": (number(math.isfinite), "finite (m)"),
    "republish_period": (number(lambda x: x > 0), "> 0 s"),
    "start_subscribers": (integer(0), "an integer >= 0"),
    "clock_divider": (integer(1), "an integer >= 1"),
    "command_timeout": (number(lambda x: x >= 0), ">= 0 s (0 = off)"),
    "max_external_force": (number(lambda x: x > 0), "> 0 N"),
    "discovery_time": (number(lambda x: x >= 0), ">= 0 s"),
    "recorder_timeout": (number(lambda x: x > 0), "> 0 s"),
}
# Conditions reported as WARN on /diagnostics (the others are normal operation).
WARN_CONDITIONS = {"end_stop", "cavitation", "relief_open"}


def _realtime_priority(tid: int, priority: int) -> bool:
    """SCHED_FIFO for a thread where allowed (root or CAP_SYS_NICE); False elsewhere."""
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


class PlantNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_plant", **kwargs)
        values = declare_section(self, "eha_plant")
        node_values, model_values = split(values, PLANT_NODE_KEYS)
        self.cfg = check_rules(node_values, _NODE_RULES)
        self.params = EhaParams.from_dict(model_values)
        y0 = initial_state(pack(self.params)[0], self.cfg["initial_position"])
        cls = LinearEhaPlant if self.cfg["model"] == "linear" else EhaPlant
        self.plant = cls(self.params, y0)
        self.dt = 1.0 / self.cfg["rate"]
        self.lockstep = self.cfg["clock_mode"] == "lockstep"
        refuse_changes(self)

        self._pubs = [self.create_publisher(c.TYPES[t], t, c.QOS) for t in
                      (c.JOINT_STATES, c.CHAMBER1_PRESSURE, c.CHAMBER2_PRESSURE,
                       c.ACCUMULATOR_PRESSURE, c.MOTOR_CURRENT)]
        self._clock_pub = self.create_publisher(c.TYPES[c.CLOCK], c.CLOCK, c.QOS) if self.lockstep else None
        self.create_subscription(c.TYPES[c.VOLTAGE_COMMAND], c.VOLTAGE_COMMAND, self._on_voltage, c.QOS,
                                 raw=True)
        self.create_subscription(c.TYPES[c.EXTERNAL_FORCE], c.EXTERNAL_FORCE, self._on_force, c.QOS)
        self.recorders = RecorderTable(self.cfg["recorder_timeout"])
        self._left_out = False  # recorders in the graph that never spoke were left out
        self._waiting_on: list[str] = []  # recorders the current tick waits for
        self._held_since: float | None = None  # since when (monotonic s), and the longest (s)
        self.longest_hold = 0.0
        if self.lockstep:
            self.create_subscription(c.RECEIPT_TYPE, c.RECORDED, self._on_receipt, c.QOS)

        self.voltage = 0.0
        self.force = 0.0
        self.tick = 0
        self.counts = {"voltage": 0, "force": 0, "rejected": 0, "clamped": 0, "stale": 0,
                       "overruns": 0, "retried_ticks": 0, "recorder_holds": 0}
        self._periods = np.zeros(PERIOD_WINDOW)  # real time: ring of the last tick periods (s)
        self._n_periods = 0
        self.stopped = self.failed = False
        self._got_voltage = False
        self._forces: list[tuple[int, float]] = []  # lockstep: announced (tick ns, force)
        self._force_until = -1  # lockstep: the announcement reaches this tick (ns)
        self._optional = [True] * 4  # the pressure and current topics have subscribers
        self._last_progress = self._last_command = time.monotonic()
        self._t_start = time.monotonic()
        self.watchdog = False  # no voltage command for longer than command_timeout
        publish_status(self, self.status,
                       (lambda: c.to_stamp(self._tick_time())) if self.lockstep else None)
        self._check_subscribers()
        if self.lockstep:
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

    # --- inputs ---------------------------------------------------------------------

    def _on_voltage(self, data: bytes) -> None:
        try:
            t_ns, u = c.voltage_of(data)
        except c.MessageError as exc:
            self.counts["rejected"] += 1
            warn_once(self, "voltage", f"voltage command refused: {exc}")
            return
        if self.lockstep and t_ns != self._tick_ns():
            self.counts["stale"] += 1
            return
        self.counts["voltage"] += 1
        self.voltage = u
        self._last_command = time.monotonic()
        if self.watchdog:
            self.watchdog = False
            self.get_logger().info("voltage commands are back: watchdog released")
        if self.lockstep:
            self._got_voltage = True
            self._try_step()

    def _on_force(self, msg) -> None:
        f = msg.wrench.force.x
        if not math.isfinite(f):
            self.counts["rejected"] += 1
            warn_once(self, "force", f"non-finite external force refused: {f!r}")
            return
        self.counts["force"] += 1
        limit = self.cfg["max_external_force"]
        if abs(f) > limit:
            self.counts["clamped"] += 1
            warn_once(self, "force_clamp", f"external force {f!r} N clamped to +/-{limit} N")
            f = math.copysign(limit, f)
        if not self.lockstep:
            self.force = f
            return
        ns = c.stamp_ns(msg.header.stamp)
        if ns < self._tick_ns():
            self.counts["stale"] += 1
            return
        if ns > self._tick_ns() + FORCE_HORIZON_NS:
            self.counts["rejected"] += 1
            warn_once(self, "force_future", f"external force stamped {ns * 1e-9:.3f} s, more than "
                      f"{FORCE_HORIZON_NS * 1e-9} s ahead of the plant's tick, refused (a load "
                      "node without use_sim_time?)")
            return
        self._forces.append((ns, f))
        self._force_until = max(self._force_until, ns)
        self._try_step()

    def _on_receipt(self, msg) -> None:
        name, known = msg.source, msg.source in self.recorders.holds
        self.recorders.receipt(name, c.stamp_ns(msg.time_ref))
        if not known and name in self.recorders.holds:
            self._check_subscribers()  # it may want the pressures
            self.get_logger().info(f"recorder {name} in the handshake")
        if self.started:
            self._try_step()
        else:
            self._start_if_ready()

    # --- lockstep -------------------------------------------------------------------

    def _tick_ns(self) -> int:
        return self.tick * round(self.dt * 1e9)

    def _tick_time(self) -> float:
        return self._tick_ns() * 1e-9

    def _try_step(self) -> None:
        if self.stopped or not self._got_voltage:
            return
        tick_ns = self._tick_ns()
        if self.cfg["wait_for_load"] and self._force_until < tick_ns:
            return
        self._waiting_on = self.recorders.waiting_for(self.tick + 1, round(self.dt * 1e9))
        if self._waiting_on:
            if self._held_since is None:  # a tick held back (counted once, however long)
                self.counts["recorder_holds"] += 1
                self._held_since = time.monotonic()
            return
        if self._held_since is not None:
            self.longest_hold = max(self.longest_hold, time.monotonic() - self._held_since)
            self._held_since = None
        while self._forces and self._forces[0][0] <= tick_ns:
            self.force = self._forces.pop(0)[1]
        rtf = self.cfg["real_time_factor"]
        if rtf > 0:  # pace: simulated time may not run ahead of rtf x wall time
            ahead = (self.tick + 1) * self.dt / rtf - (time.monotonic() - self._t_start)
            if ahead > 0:
                time.sleep(ahead)
        if not self._step():
            return
        self._got_voltage = False
        self._last_progress = time.monotonic()
        self._publish_tick()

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
            warn_once(self, "retry", f"{exc}; retrying the tick in {RETRY_SPLIT} parts")
            try:
                for _ in range(RETRY_SPLIT):
                    self.plant.step(self.dt / RETRY_SPLIT, u, self.force)
            except IntegrationError as exc2:
                self.stopped = self.failed = True
                self.get_logger().error(f"plant stopped: {exc2}")
                return False
        self.tick += 1
        stop = self.cfg["stop_time"]
        if stop > 0 and self.tick * self.dt >= stop - 1e-9:
            self.stopped = True
            wall = time.monotonic() - self._t_start
            self.get_logger().info(f"stop_time {stop} s reached after {self.tick} ticks in "
                                   f"{wall:.3f} s wall (real-time factor {stop / wall:.2f}); "
                                   f"held back by recorders {self.counts['recorder_holds']} times, "
                                   f"longest {self.longest_hold:.3f} s")
        return True

    def _publish_tick(self) -> None:
        self._publish_state(self._tick_ns(), clock=self.tick % self.cfg["clock_divider"] == 0)

    def _publish_state(self, stamp_ns: int, clock: bool = False, current: bool = True) -> None:
        """The state topics; a tick sent again leaves out the (unstamped) current, which a
        reader could not tell from the next tick's."""
        s = self.plant.state
        # the controller's input first: it is the critical path of the lockstep loop
        self._pubs[0].publish(c.joint_state_message(s, stamp_ns, self.params.piston_area,
                                                    self.params.torque_constant))
        if clock:
            self._clock_pub.publish(cdr.clock(stamp_ns))
        wanted = self._optional if current else self._optional[:3] + [False]
        for pub, msg in zip(self._pubs[1:], c.optional_messages(s, stamp_ns, wanted), strict=True):
            if msg is not None:
                pub.publish(msg)

    def _check_subscribers(self) -> None:
        self._optional = [pub.get_subscription_count() > 0 for pub in self._pubs[1:]]

    def _start_if_ready(self) -> None:
        """Publish tick 0 once the nodes started before the plant are discovered
        (discovery_time), every recorder among them is matched (its first receipt; at most
        HELLO_S more: a recorder killed a moment ago stays in the graph for a while) and
        start_subscribers subscribers are known (the graph knows a subscriber a little before
        its data path is matched, so that count must hold over one more republish period)."""
        waited = time.monotonic() - self._t_start
        if waited < self.cfg["discovery_time"]:
            return
        unheard = self.count_publishers(c.RECORDED) - len(self.recorders.holds)
        if unheard > 0 and waited < self.cfg["discovery_time"] + HELLO_S:
            return
        if unheard > 0 and not self._left_out:
            self._left_out = True
            self.get_logger().error(f"{unheard} recorder(s) never said they were matched: "
                                    "starting without them")
        need = self.cfg["start_subscribers"]
        if self._gate.open(self._pubs[0].get_subscription_count() >= need) or need == 0:
            self._check_subscribers()
            self.get_logger().info("tick 0; recorders in the handshake: "
                                   f"{', '.join(sorted(self.recorders.holds)) or 'none'}")
            self.started = True
            self._last_progress = self._t_start = time.monotonic()
            self._publish_tick()

    def _missing(self) -> list[str]:
        """Lockstep: the inputs the current tick still waits for."""
        return [name for name, got, needed in (
            (c.VOLTAGE_COMMAND, self._got_voltage, True),
            (c.EXTERNAL_FORCE, self._force_until >= self._tick_ns(), self.cfg["wait_for_load"]))
            if needed and not got]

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
        if self._waiting_on and not missing:
            for name in self.recorders.drop_silent(self._waiting_on, self._tick_ns()):
                self.get_logger().error(
                    f"recorder {name} silent for {self.cfg['recorder_timeout']} s at tick "
                    f"{self.tick}: dropped from the handshake, its recording misses ticks from here")
            self._try_step()
            if not set(self._waiting_on) & set(self.recorders.fresh()):
                return
        elif missing:
            warn_once(self, "waiting", f"tick {self.tick} waits for {missing} (start the "
                            "controller and the load node, or set wait_for_load:=false)")
        self._publish_state(self._tick_ns(), clock=True, current=False)

    # --- real time ------------------------------------------------------------------

    def _realtime_loop(self) -> None:
        try:
            self._realtime_ticks()
        except Exception as exc:  # the tick thread must not end silently
            self.stopped = self.failed = True
            self.get_logger().error(f"real-time loop stopped: {type(exc).__name__}: {exc}")

    def _realtime_ticks(self) -> None:
        # The executor's thread must hand the GIL back within a fraction of a tick (Python's
        # default switch interval is 5 ms), and sleep() alone wakes up late by ~0.1 ms: sleep
        # to SPIN_S before the deadline, then spin.
        sys.setswitchinterval(5e-5)
        _realtime_priority(threading.get_native_id(), RT_PRIORITY)
        next_t = time.perf_counter()
        last = None
        while not self._rt_stop.is_set() and not self.stopped:
            next_t += self.dt
            delay = next_t - time.perf_counter() - SPIN_S
            if delay > 0:
                time.sleep(delay)
            while time.perf_counter() < next_t:
                pass
            now = time.perf_counter()
            if last is not None:
                self._periods[self._n_periods % PERIOD_WINDOW] = now - last
                self._n_periods += 1
                if now - last > 2 * self.dt:
                    self.counts["overruns"] += 1
            last = now
            if now - next_t > 10 * self.dt:  # hopelessly behind: resynchronise, do not burst
                next_t = now
            self._check_watchdog(time.monotonic())
            if not self._step(0.0 if self.watchdog else self.voltage):
                break
            self._publish_state(self.get_clock().now().nanoseconds)

    def period_stats(self) -> dict[str, float]:
        """Tick period statistics in ms (mean, p99, max, overruns: periods over twice the
        nominal) over the last PERIOD_WINDOW ticks; counts["overruns"] has all since start."""
        p = self._periods[:min(self._n_periods, PERIOD_WINDOW)] * 1e3
        if len(p) == 0:
            return {"mean_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "overruns": 0}
        return {"mean_ms": float(p.mean()), "p99_ms": float(np.percentile(p, 99)),
                "max_ms": float(p.max()), "overruns": int(np.count_nonzero(p > 2e3 * self.dt))}

    # --- parameters and diagnostics -------------------------------------------------

    def status(self) -> Status:
        conditions = sorted(self.plant.conditions)
        level, message = OK, "running" if not self.stopped else "stopped at stop_time"
        warn = sorted(WARN_CONDITIONS & set(conditions))
        if warn or self.counts["rejected"] or (not self.lockstep and self.period_stats()["overruns"]):
            level, message = WARN, "running; " + (", ".join(warn) or "inputs rejected or late ticks")
        if self.lockstep and self.started and not self.stopped and \
                time.monotonic() - self._last_progress > max(self.cfg["command_timeout"], 1.0):
            waits = self._missing() or [f"recorder {n}" for n in self._waiting_on]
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
                  **{f"{k}_count": v for k, v in self.counts.items()}}
        if not self.lockstep:
            values.update({f"period_{k}": v for k, v in self.period_stats().items()})
        return level, message, values

    def destroy_node(self) -> None:
        if not self.lockstep:
            self._rt_stop.set()
            self._rt_thread.join(timeout=1.0)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
