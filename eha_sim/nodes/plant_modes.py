"""The plant node's two clock modes: how each takes the inputs, when it steps, what it reports.

LockstepMode: the plant owns simulated time. For tick k the node publishes the state stamped
t_k (and /clock every clock_divider ticks); the next tick comes when the handshake allows it
(lockstep.py: the voltage command stamped t_k, the load's announcement, the recorders'
receipts). A tick nobody answers within republish_period (wall) is published again, /clock
included, so late joiners catch up; a recorder silent for recorder_timeout is dropped from the
handshake. RealtimeMode: a thread steps the plant every 1/rate s of wall time (realtime.py)
with the latest commands, stamps with the wall clock, counts overruns and falls to the safe
state when the commands stop (the watchdog).
"""

from __future__ import annotations

import sys
import threading
import time

from eha_msgs_py import contract
from eha_msgs_py.priority import REFUSED, TICK_PRIORITY, process_priority, realtime_priority
from eha_msgs_py.start_gate import StartGate
from eha_sim.nodes.lockstep import FORCE_HORIZON_NS, MATCH_S, Lockstep
from eha_sim.nodes.realtime import READING_S, GridStamps, Ticker

INPUT_TOPICS = {"voltage": contract.VOLTAGE_COMMAND, "load": contract.EXTERNAL_FORCE}


class LockstepMode:
    def __init__(self, node) -> None:
        self.node, cfg = node, node.cfg
        self.lock = Lockstep(round(node.dt * 1e9), cfg["wait_for_load"], node.recorders,
                             cfg["discovery_time"], len(node.actuators))
        self.started = False
        self.last_progress = time.monotonic()
        # receipts of the recorders in the node's namespace and in each hosted actuator's
        self._receipt_topics = sorted({node.resolve_topic_name(contract.relative(
            contract.RECORDED, name)) for name in ("", *(a.name for a in node.actuators))})
        for topic in self._receipt_topics:
            node.create_subscription(contract.RECEIPT_TYPE, topic, self._on_receipt, contract.QOS)
        # the subscriber count must hold from one republish timer call to the next
        self._gate = StartGate(0.5 * cfg["republish_period"])
        node.create_timer(cfg["republish_period"], self._republish)

    @property
    def tick(self) -> int:
        return self.lock.tick

    def stamp(self):
        return contract.to_stamp(self.lock.tick_ns * 1e-9)

    def start(self) -> None:
        self._start_if_ready()

    def stop(self) -> None:
        pass

    # --- inputs ---------------------------------------------------------------------

    def takes_voltage(self, stamp_ns: int, actuator: int) -> bool:
        return self.lock.voltage(stamp_ns, actuator)

    def force(self, stamp_ns: int, force: float, actuator: int) -> None:
        counts = self.node.actuators[actuator].counts
        verdict = self.lock.force(stamp_ns, force, actuator)
        if verdict == "stale":
            counts["stale"] += 1
        elif verdict == "ahead":  # on another clock: a load node still on the wall clock
            counts["other_clock"] += 1  # (said while the tick waits for its load: missing())
        else:
            self.try_step()

    def _on_receipt(self, msg) -> None:
        node, recorders = self.node, self.node.recorders
        name, known = msg.source, msg.source in recorders.holds
        recorders.receipt(name, contract.time_ns(msg.time_ref))
        if not known and name in recorders.holds:
            node.check_subscribers()  # it may want the pressures
            node.get_logger().info(f"recorder {name} in the handshake")
        if self.started:
            self.try_step()
        else:
            self._start_if_ready()

    # --- stepping -------------------------------------------------------------------

    def try_step(self) -> None:
        node = self.node
        while not node.stopped and self.lock.may_step(time.monotonic()):
            for a in node.actuators:
                a.force = self.lock.force_at_tick(a.force, a.index)
            rtf = node.cfg["real_time_factor"]
            if rtf > 0:  # pace: simulated time may not run ahead of rtf x wall time
                ahead = (self.tick + 1) * node.dt / rtf - (time.monotonic() - node.t_start)
                if ahead > 0:
                    time.sleep(ahead)
            if not node.step():
                return
            self.last_progress = time.monotonic()
            node.publish_state(self.lock.tick_ns, clock=self.tick % node.cfg["clock_divider"] == 0)
            self._hold_dropped()

    def _hold_dropped(self) -> None:
        """The ticks whose frame the sensors dropped are answered by the held voltage."""
        for a in self.node.actuators:
            if a.dropped:
                self.lock.hold_voltage(a.index)

    def stepped(self) -> None:
        self.lock.stepped()

    def _start_if_ready(self) -> None:
        """Publish tick 0 once the handshake allows it (Lockstep.may_start: discovered, every
        recorder heard, start_recorders of them at least, every subscriber of the state topics
        matched) and start_subscribers
        subscribers are known (the graph knows a subscriber a little before its data path is
        matched, so that count must hold over one more republish period)."""
        node, lock = self.node, self.lock
        left_out = lock.left_out
        # a recorder the graph shows, or one of start_recorders not in the graph yet (its
        # receipt publisher can be discovered after its subscriptions are matched)
        unheard = max(sum(map(node.count_publishers, self._receipt_topics)),
                      node.cfg["start_recorders"]) - len(node.recorders.holds)
        unmatched = node.unmatched_subscribers()
        if not lock.may_start(time.monotonic() - node.t_start, unheard, unmatched):
            return
        if lock.left_out and not left_out:
            node.get_logger().error(f"{unheard} recorder(s) never said they were matched: "
                                    "starting without them")
        if unmatched:
            node.warn_once("unmatched", f"{unmatched} subscriber(s) of the state topics not "
                           "matched yet: they may miss tick 0")
        need = node.cfg["start_subscribers"]
        if self._gate.open(node.state_subscribers() >= need) or need == 0:
            node.check_subscribers()
            node.get_logger().info("tick 0; recorders in the handshake: "
                                   f"{', '.join(sorted(node.recorders.holds)) or 'none'}")
            self.started = True
            self.last_progress = node.t_start = time.monotonic()
            node.publish_state(0, clock=True)
            self._hold_dropped()
            self.try_step()

    def missing(self) -> list[str]:
        """The input topics the current tick still waits for (with the forces refused as
        stamped on another clock, more than FORCE_HORIZON_NS ahead of the tick)."""
        out = []
        for i, name in self.lock.missing():
            a = self.node.actuators[i]
            other = a.counts["other_clock"] if name == "load" else 0
            out.append(a.topic(INPUT_TOPICS[name]) + (
                f" ({other} forces stamped more than {FORCE_HORIZON_NS * 1e-9:g} s ahead of the "
                "tick, refused: a load node on another clock?)" if other else ""))
        return out

    def _republish(self) -> None:
        """Every republish_period: a tick that waits is sent again (without the current) for a
        node that joined late, except when it waits only for recorders that already hold
        ticks (they are behind, not missing it); those silent for recorder_timeout are
        dropped from the handshake."""
        node, lock = self.node, self.lock
        node.check_subscribers()
        if not self.started:
            self._start_if_ready()
            return
        if node.stopped or time.monotonic() - self.last_progress <= node.cfg["republish_period"]:
            return
        missing = self.missing()
        if lock.waiting_on and not missing:
            for name in node.recorders.drop_silent(lock.waiting_on, lock.tick_ns):
                node.get_logger().error(
                    f"recorder {name} silent for {node.cfg['recorder_timeout']} s at tick "
                    f"{self.tick}: dropped from the handshake, its recording misses ticks from here")
            self.try_step()
            if not lock.fresh_waited():
                return
        elif missing and self._stalled():
            node.warn_once("waiting", f"tick {self.tick} waits for {missing} (start the "
                           "controller and the load node, or set wait_for_load:=false)")
        node.publish_state(lock.tick_ns, clock=True, current=False)

    # --- report ---------------------------------------------------------------------

    def holds(self) -> tuple[int, float]:
        """(ticks held back by recorders, the longest hold in s)."""
        return self.lock.holds, self.lock.longest_hold

    def late(self) -> bool:
        return False

    def waiting(self) -> list[str] | None:
        """What simulated time waits for, when it has stopped for longer than it should."""
        if self.started and not self.node.stopped and self._stalled():
            return self.missing() or [f"recorder {n}" for n in self.lock.waiting_on]
        return None

    def _stalled(self) -> bool:
        """Simulated time has stood still longer than a start or a slow answer explains."""
        return time.monotonic() - self.last_progress > max(self.node.cfg["command_timeout"], 1.0)

    def values(self) -> dict:
        return {}


class RealtimeMode:
    def __init__(self, node) -> None:
        self.node = node
        self.ticker = Ticker(node.dt)
        self.grid = GridStamps(node.dt)
        self.ticks = 0
        # the stamp (ns, the node's clock) of simulated time 0, as of the latest tick: what
        # the ground truth's fault times are shifted by (lockstep stamps are simulated time)
        self.offset_ns: int | None = None
        node.create_timer(node.cfg["republish_period"], node.check_subscribers)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self.priority: bool | None = None  # SCHED_FIFO granted (None: not asked yet)

    @property
    def tick(self) -> int:
        return self.ticks

    stamp = None  # /diagnostics stamped by the node's clock

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)

    def takes_voltage(self, stamp_ns: int, actuator: int) -> bool:
        return True

    def force(self, stamp_ns: int, force: float, actuator: int) -> None:
        self.node.actuators[actuator].force = force

    def try_step(self) -> None:
        pass  # the tick thread steps

    def stepped(self) -> None:
        self.ticks += 1

    def _loop(self) -> None:
        try:
            self._ticks()
        except Exception as exc:  # the tick thread must not end silently
            self.node.stopped = self.node.failed = True
            self.node.get_logger().error(f"real-time loop stopped: {type(exc).__name__}: {exc}")

    def _ticks(self) -> None:
        # The executor's thread must hand the GIL back within a fraction of a tick (Python's
        # default switch interval is 5 ms).
        sys.setswitchinterval(5e-5)
        node = self.node
        # every thread of the node's process (the executor's that takes the commands, DDS's),
        # then the tick's above them
        self.priority = process_priority() is not False and realtime_priority(0, TICK_PRIORITY)
        if not self.priority:
            node.get_logger().warning(REFUSED.format(what="the ticks and the commands"))
        self._await_subscribers()
        while not self._stop.is_set() and not node.stopped:
            self.ticker.wait()
            # the state is stamped with its tick's deadline, as a drive stamps the instant it
            # samples (a tick computed late is late, not at another time): on the tick grid
            stamp, step = self.grid.stamp(self.ticker.index, self._clock_reading())
            if step:
                node.get_logger().warning(f"the clock stepped by {step * 1e-9:+.3f} s: states "
                                          "are stamped on it from this tick on")
            node.counts["overruns"] = self.ticker.overruns
            now = time.monotonic()
            for a in node.actuators:
                self._check_watchdog(a, now)
                # the tick steps on the answer to the last state, unless it came too late
                last = node.last_stamp_ns
                a.counts["late_command"] += last is not None and a.voltage_ns != last
            if not node.step():
                break
            node.publish_state(stamp)
            first = self.offset_ns is None
            self.offset_ns = stamp - round(node.tick_time(node.tick) * 1e9)
            if first:  # the truth sent at start guessed it
                node.publish_truth()

    def _clock_reading(self) -> int | None:
        """The node's clock at the tick's deadline (ns), read between two readings of the
        ticker's clock; None if those lie more than READING_S apart (the thread was held) in
        each of three tries (for the first tick: the closest of them)."""
        best = None
        for _ in range(3):
            before = self.ticker.since_deadline()
            now = self.node.get_clock().now().nanoseconds
            after = self.ticker.since_deadline()
            if best is None or after - before < best[0]:
                best = (after - before, now - round(0.5 * (before + after) * 1e9))
            if after - before <= READING_S:
                return best[1]
        return best[1] if self.grid.origin_ns is None else None

    def _await_subscribers(self) -> None:
        """Tick 0 waits for start_subscribers subscribers of the state (held for half a
        republish period, `StartGate`) and every subscriber the graph knows matched (MATCH_S
        at most, as in lockstep, then with a WARN), so a recorder started before the plant
        has it from tick 0."""
        node, need = self.node, self.node.cfg["start_subscribers"]
        if need == 0:
            return
        node.get_logger().info(f"tick 0 waits for {need} subscriber(s) of the state")
        gate, matched_by = StartGate(0.5 * node.cfg["republish_period"]), None
        while not self._stop.wait(0.01):
            if not gate.open(node.state_subscribers() >= need):
                matched_by = None
                continue
            matched_by = matched_by or time.monotonic() + MATCH_S
            unmatched = node.unmatched_subscribers()
            if not unmatched or time.monotonic() > matched_by:
                break
        else:
            return
        if unmatched:
            node.warn_once("unmatched", f"{unmatched} subscriber(s) of the state topics not "
                           "matched yet: they may miss the first ticks")
        node.get_logger().info(f"tick 0: {need} subscriber(s) of the state matched after "
                               f"{time.monotonic() - node.t_start:.2f} s")
        node.t_start = time.monotonic()

    def _check_watchdog(self, a, now: float) -> None:
        """The actuator's watchdog (watchdog.py) on this tick: a trip that begins is logged,
        and commands back after an outage."""
        said = a.watchdog.check(now, a.plant.time)
        if said is None:
            return
        text = f"{a.topic(contract.VOLTAGE_COMMAND)}: {said[1]}"
        if said[0] == "error":  # (an rclpy log call has one severity per line)
            self.node.get_logger().error(text)
        else:
            self.node.get_logger().info(text)

    def holds(self) -> tuple[int, float]:
        return 0, 0.0

    def late(self) -> bool:
        return self.ticker.late()

    def waiting(self) -> list[str] | None:
        return None

    def values(self) -> dict:
        return {"realtime_priority": str(self.priority).lower(),
                **{f"period_{k}": v for k, v in self.ticker.stats().items()}}
