"""ROS 2 node `eha_plant`: the EHA model on topics, in lockstep or in real time.

The node holds what both clock modes share: the parameters, the actuators it hosts (one in its
own namespace, or several on one simulated clock: actuator.py), the step of them all and
/diagnostics (one status per actuator). How time advances is the mode's (plant_modes.py): in
lockstep the plant owns simulated time and steps when the handshake allows it (lockstep.py);
in real time a thread steps it every 1/rate s of wall time (realtime.py).

The pressure and current topics are published only while somebody subscribes (checked with
the republish timer) or a recorder is in the lockstep handshake, which keeps the per-tick
message count low.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node

from eha_msgs_py import cdr, contract
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_statuses, status_name
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import WarnOnce, declare_section, refuse_changes, split
from eha_msgs_py.receipt import RecorderTable
from eha_sim.errors import FaultError
from eha_sim.model import EhaParams, initial_state, pack, sensors
from eha_sim.model._jit import COMPILED
from eha_sim.model.faults import Fault, parse_faults
from eha_sim.model.params import (
    PLANT_NODE_KEYS,
    PLANT_NODE_RULES,
    node_section,
    rule_texts,
    texts,
)
from eha_sim.model.rules import check_rules
from eha_sim.model.sensors import Sensors, sensor_specs
from eha_sim.nodes.actuator import Actuator
from eha_sim.nodes.plant_modes import LockstepMode, RealtimeMode
from eha_sim.nodes.realtime import LATE_SHARE, LATE_WINDOW
from eha_sim.solvers import make_plant

# Conditions reported as WARN on /diagnostics (the others are normal operation).
WARN_CONDITIONS = {"end_stop", "cavitation", "relief_open"}
NOT_COMPILED = ("model not compiled (numba not installed, or NUMBA_DISABLE_JIT=1): it runs as "
                "plain Python, several times slower, and a real-time plant overruns; install "
                "numba")


class PlantNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_plant", **kwargs)
        self.warn_once = WarnOnce(self.get_logger())
        values, self.unknown_parameters = declare_section(
            self, *node_section("eha_plant"), {**texts(PLANT_NODE_RULES), **rule_texts(),
                                               **sensors.rule_texts()}, read_only=True,
            writable=("faults",))
        node_values, model_values = split(values, PLANT_NODE_KEYS)
        sensor_values, model_values = split(model_values, [
            k for k in model_values if k.split(".")[0] in sensors.SENSOR_KEYS])
        self.cfg = check_rules(node_values, PLANT_NODE_RULES)
        self.params = EhaParams.from_dict(model_values)
        specs, seed = sensor_specs(sensor_values)
        y0 = initial_state(pack(self.params)[0], self.cfg["initial_position"])
        self.dt = 1.0 / self.cfg["rate"]
        names = self.cfg["actuators"] or [""]
        # per actuator: the faults in force
        self.faults: list[list[Fault]] = faults_per_actuator(self.cfg["faults"], names)
        refuse_changes(self, {"faults": self._set_faults})
        lockstep = self.cfg["clock_mode"] == "lockstep"
        prefix = self.cfg["joint_prefix"]
        self.actuators = [
            Actuator(self, i, name, make_plant(self.cfg["model"], self.params, y0),
                     contract.joint_names(f"{prefix}{name}_" if name else prefix),
                     Sensors(specs, self.dt, seed, i), self.faults[i])
            for i, name in enumerate(names)]
        self._truth_pubs = [contract.publisher(self, contract.INJECTED_FAULTS, contract.QOS_LATCHED,
                                               actuator=a.name) for a in self.actuators]
        self._clock_pub = contract.publisher(self, contract.CLOCK) if lockstep else None
        self.publish_truth(0)
        self.recorders = RecorderTable(self.cfg["recorder_timeout"])
        self.counts = {"overruns": 0}
        self.last_stamp_ns: int | None = None  # the stamp of the last state sent (not again)
        self.stopped = self.failed = False
        self.ready_s = self._warm_up(y0)
        self.t_start = time.monotonic()
        self.mode = LockstepMode(self) if lockstep else RealtimeMode(self)
        publish_statuses(self, self.statuses, self.mode.stamp)
        self.check_subscribers()
        self.get_logger().info(self.describe())
        if not COMPILED:
            self.get_logger().warning(NOT_COMPILED)
        self.mode.start()

    def _warm_up(self, y0) -> float:
        """One tick of a plant of its own before tick 0: numba's compiled model loaded from
        its cache, or compiled on the first start after an install (seconds), before the
        first tick rather than in it. Returns the seconds it took."""
        t0 = time.monotonic()
        plant = make_plant(self.cfg["model"], self.params, y0)
        plant.step(self.dt, 0.0, 0.0)
        _ = plant.state, plant.conditions  # (what the status timer calls)
        return time.monotonic() - t0

    # --- injected faults ------------------------------------------------------------

    def _set_faults(self, texts) -> str:
        """`faults` set while running: each entry without a start starts on the next tick
        (one unchanged keeps its start), a new one's start must not be past; '' if taken,
        else why not (nothing changes)."""
        t_next = self.tick_time(self.tick + 1)
        try:
            faults = [[self._kept(f, i) for f in fs] for i, fs in enumerate(faults_per_actuator(
                texts, [a.name for a in self.actuators], default_start=t_next))]
            for i, fs in enumerate(faults):
                for f in fs:  # a new start (not one in force, as printed) must not be past
                    if f.start < t_next - 1e-9 and not any(
                            g.name == f.name and abs(g.start - f.start) <= self.dt / 2
                            for g in self.faults[i]):
                        raise FaultError(f"fault {f.name}: start={f.start:g} s is past (the plant "
                                         f"is at {t_next:.3f} s); leave start out to start it on "
                                         "the next tick")
            for a, fs in zip(self.actuators, faults, strict=True):
                a.check_faults(fs)
        except FaultError as exc:
            return str(exc)
        for a, fs in zip(self.actuators, faults, strict=True):
            a.set_faults(fs)
        self.faults = faults
        self.publish_truth(round(t_next * 1e9))
        said = [f"{a.name}/{f.text()}" if a.name else f.text()
                for a, fs in zip(self.actuators, faults, strict=True) for f in fs]
        self.get_logger().info("faults injected: " + ("; ".join(said) or "none (healed)"))
        return ""

    def _kept(self, fault: Fault, i: int) -> Fault:
        """An entry equal to a fault in force on actuator i but for the start it was given by
        default."""
        return next((f for f in self.faults[i] if (f.name, f.size, f.ramp, f.end) ==
                     (fault.name, fault.size, fault.ramp, fault.end) and fault.start_by_default),
                    fault)

    def publish_truth(self, stamp_ns: int = 0) -> None:
        """The faults in force on each actuator, stamped with the tick they act from (real
        time: now, on the ROS clock the states are stamped with, and the fault times with
        the stamp of simulated time 0: `clock_offset`)."""
        offset = 0
        if self._clock_pub is None:
            stamp_ns = self.get_clock().now().nanoseconds
            # before the first tick (no mode yet, or no offset): simulated time 0 is now
            offset = getattr(getattr(self, "mode", None), "offset_ns", None) or stamp_ns
        for pub, faults in zip(self._truth_pubs, self.faults, strict=True):
            pub.publish(contract.faults_message(stamp_ns, faults, offset))

    def describe(self) -> str:
        """One line on what it does: mode, rate, topics, what it waits for."""
        cfg = self.cfg
        states = ", ".join(f"{a.pubs[0].topic_name} ({a.joints[0]})" for a in self.actuators)
        inputs = [a.topic(t) for a in self.actuators for t in (
            contract.VOLTAGE_COMMAND, *([contract.EXTERNAL_FORCE] * cfg["wait_for_load"]))]
        if cfg["clock_mode"] == "lockstep":
            how = (f"each tick waits for {', '.join(inputs)} and the recorders; /clock every "
                   f"{cfg['clock_divider']} ticks; tick 0 after {cfg['discovery_time']:g} s")
        else:
            how = (f"latest commands, safe state after {cfg['command_timeout']:g} s without "
                   "a voltage command")
        stop = f", stop at {cfg['stop_time']:g} s" if cfg["stop_time"] else ""
        ready = "compiled" if COMPILED else "NOT compiled"
        return (f"{cfg['model']} model ({ready}, ready in {self.ready_s:.2f} s), "
                f"{cfg['clock_mode']} at {cfg['rate']:g} Hz{stop}: states on {states}; {how}")

    @property
    def tick(self) -> int:
        """Ticks stepped since the start."""
        return self.mode.tick

    def tick_time(self, tick: int) -> float:
        """The time of a tick (s) as its stamp gives it (integer ns, times 1e-9)."""
        return tick * round(self.dt * 1e9) * 1e-9

    # --- stepping and publishing ----------------------------------------------------

    def step(self) -> bool:
        """One tick of every actuator; if one fails even in parts, the plant stops (state kept,
        ERROR on /diagnostics)."""
        for a in self.actuators:
            why = a.step(self.dt)
            if why:
                self.stopped = self.failed = True
                self.get_logger().error(f"plant stopped: {a.name + ': ' if a.name else ''}{why}")
                return False
        t = self.tick_time(self.tick + 1)
        for a in self.actuators:
            a.sample(t)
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
        states = [a.measured for a in self.actuators]
        for a, s in zip(self.actuators, states, strict=True):  # the controllers' input first:
            a.publish_joint_state(stamp_ns, s)  # the lockstep loop's critical path
        if clock:
            self._clock_pub.publish(cdr.clock(stamp_ns))
        for a, s in zip(self.actuators, states, strict=True):
            a.publish_optional(stamp_ns, s, current)
        if current:  # what the step to this tick applied, stamped with the tick it began at
            if self.last_stamp_ns is not None:
                for a in self.actuators:
                    a.publish_applied(self.last_stamp_ns)
            self.last_stamp_ns = stamp_ns

    def check_subscribers(self) -> None:
        for a in self.actuators:
            a.check_subscribers(bool(self.recorders.holds))

    def state_subscribers(self) -> int:
        """Subscribers of eha/joint_states matched by its publisher (the fewest of the actuators)."""
        return min(a.pubs[0].get_subscription_count() for a in self.actuators)

    def unmatched_subscribers(self) -> int:
        """Subscribers of the state topics the graph knows and the publishers have not matched
        yet (a message sent now does not reach them)."""
        return sum(max(0, self.count_subscribers(pub.topic_name) - pub.get_subscription_count())
                   for a in self.actuators for pub in a.pubs)

    # --- diagnostics ----------------------------------------------------------------

    def statuses(self) -> dict[str, Status]:
        """One status per actuator, named as if its node ran in the actuator's namespace."""
        clocks = self.count_publishers(contract.CLOCK) if self._clock_pub is not None else 1
        return {status_name(self, a.name): self.status(a, clocks) for a in self.actuators}

    def status(self, a: Actuator, clocks: int = 1) -> Status:
        conditions = sorted(a.plant.conditions)
        state = "running" if not self.stopped else "stopped at stop_time"
        level, message = OK, state
        warn = sorted(WARN_CONDITIONS & set(conditions))
        if a.counts["rejected"]:
            warn.append(f"{a.counts['rejected']} input(s) rejected")
        if self.mode.late():
            warn.append(f"late ticks (over {LATE_SHARE:.0%} of the last {LATE_WINDOW})")
        if not COMPILED:
            warn.append("model not compiled")
        watch, said, watch_values = a.watchdog.report(time.monotonic())
        if watch == "warn":
            warn.append(said)
        if warn:
            level, message = WARN, f"{state}; " + ", ".join(warn)
        waits = self.mode.waiting()
        if waits is not None:
            level, message = ERROR, f"waiting for {', '.join(waits) or 'progress'}: simulated time stops"
        if self.recorders.dropped:
            at = ", ".join(f"{n} at {t * 1e-9:.3f} s" for n, t in self.recorders.dropped.items())
            level, message = ERROR, f"recorder(s) dropped from the handshake, missing ticks: {at}"
        if clocks > 1:
            level, message = ERROR, (
                f"{clocks} publishers of /clock: one simulated clock per graph (host several "
                "actuators in one plant node: actuators:=[...])")
        faults = self.faults[a.index]
        if faults and level == OK:
            level, message = WARN, f"running; faults injected: {', '.join(f.name for f in faults)}"
        if watch == "error":
            level, message = ERROR, said
        if self.failed:
            level, message = ERROR, "stopped: integration failed"
        values = {"clock_mode": self.cfg["clock_mode"], "compiled": str(COMPILED).lower(),
                  "sim_time_s": f"{a.plant.time:.6f}",
                  "stopped": str(self.stopped).lower(),  # no more ticks
                  "sensors": a.sensors.describe(),
                  "faults": "; ".join(f.text() for f in faults) or "none",
                  **watch_values, "joints": ",".join(a.joints),
                  "state_topic": a.pubs[0].topic_name,
                  "ticks": self.tick, "conditions": ",".join(conditions) or "none",
                  "recorders": ",".join(sorted(self.recorders.holds)) or "none",
                  "dropped_recorders": ",".join(sorted(self.recorders.dropped)) or "none",
                  "unknown_parameters": ",".join(self.unknown_parameters) or "none",
                  **{f"{k}_count": v for k, v in {**a.counts, **self.counts}.items()},
                  "recorder_holds_count": self.mode.holds()[0], **self.mode.values()}
        return level, message, values

    def destroy_node(self) -> None:
        self.mode.stop()
        super().destroy_node()


def faults_per_actuator(texts, names: list[str], default_start: float = 0.0) -> list[list[Fault]]:
    """The `faults` entries of each hosted actuator (by `names`): `NAME ...` acts on every one,
    `ACTUATOR/NAME ...` on that one (FaultError for another name or a fault twice on one)."""
    per: dict[str, list[str]] = {n: [] for n in names}
    for text in texts:
        head, _, rest = text.strip().partition(" ")
        actuator, slash, fault = head.rpartition("/")
        if not slash:
            for entries in per.values():
                entries.append(text)
        elif actuator in per and actuator:
            per[actuator].append(f"{fault} {rest}")
        else:
            raise FaultError(f"fault {text!r}: no actuator {actuator!r} here; " + (
                f"this plant hosts {names}" if any(names) else
                "this plant hosts one actuator: leave the prefix out"))
    return [parse_faults(per[n], default_start) for n in names]


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
