"""ROS 2 node `eha_bag_recorder`: records topics into a rosbag2 bag (MCAP or sqlite3).

Subscribes to the chosen topics (default: every topic of the contract) and writes the
serialized messages without deserializing them. Every message is filed on the plant's clock,
whatever this node's use_sim_time says (as the load node follows it): simulated time once a
/clock, or a state or ground truth stamped far from the wall clock, is seen (a lockstep plant),
the wall clock once one stamped near it is (a real-time plant); what comes before is held
(a queue's worth at most, then this node's clock) and filed then. A message's timestamp is
its header stamp (or, for /clock, its time) where that is on the plant's clock: in lockstep
the simulated tick. An unstamped message (Float64), or one stamped on the other clock (the
/diagnostics of a node on the wall clock beside a lockstep plant), is filed at the plant's
time it was sent, as `ros2 bag record` files every message: the last /clock (without one, the
last state) before it, or its send time; the latter are counted per topic (`refiled`, WARN
once). Ctrl-C or SIGTERM closes the bag.

Nothing is lost without a word. Two threads of its own, off the executor:
- intake: waits on the subscriptions and takes every message with its DDS publication
  sequence number, so a message missed on any topic of one publisher is seen and counted
  (`receipt.Sequence`); a tick sent again is filtered out (`receipt.Receipt`); the message
  goes into a bounded queue (full: counted as lost, never waited for).
- writer: takes the queue, writes, fsyncs once a second, and says which ticks it has
  written on /eha/recorded, so a lockstep plant waits for it instead of overrunning it.
The losses, per topic and with the stamps around each gap, go to /diagnostics (WARN) and into
the bag's metadata.yaml (custom_data).
"""

from __future__ import annotations

import collections
import json
import math
import queue
import sys
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from eha_controller.timeline import on_wall_clock
from eha_msgs_py import contract
from eha_msgs_py.cdr import stamp_ns
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_status
from eha_msgs_py.dropouts import Silences, faults_of
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import declare_section, refuse_changes
from eha_msgs_py.receipt import GONE_NS, Receipt, Sequence
from eha_msgs_py.topics import namespace_of
from eha_sim.bags.io import STAMPED, STORAGES, BagWriter
from eha_sim.model.params import node_section, texts
from eha_sim.model.rules import check_rules, is_bool, strings

SYNC_PERIOD_S = 1.0
QUEUE_MESSAGES = 20_000  # ~2.5 s of the whole contract at 1 kHz between intake and disk
RECEIPT_EVERY = 10  # joint states written between receipts (well below receipt.WINDOW)
RECEIPT_IDLE_S = 0.5  # a receipt at least this often while alive
RECEIPT_CAUGHT_UP_S = 0.01  # and one this soon after the queue ran empty
SWITCH_S = 5e-4
STOP = object()
CUT_OFF_S = 3.0  # a tick topic silent this long (wall time), its publisher matched: cut off
RULES = {
    "output": (lambda x: isinstance(x, str), "a folder name (\"\" = eha_<date>_<time>)"),
    "storage": (lambda x: x in STORAGES, f"one of {sorted(STORAGES)}"),
    "compress": (is_bool, "true or false"),
    "topics": (strings(lambda t: t in contract.TYPES), f"topics of the contract: {sorted(contract.TYPES)}"),
}


def msgtype_name(cls) -> str:
    """`pkg/msg/Name` of a generated message class."""
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class RecorderNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_bag_recorder", **kwargs)
        values, self.unknown_parameters = declare_section(
            self, *node_section("eha_bag_recorder"), texts(RULES), read_only=True)
        check_rules(values, RULES)
        topics = list(dict.fromkeys(values["topics"])) or list(contract.TYPES)
        out = values["output"] or f"eha_{time.strftime('%Y%m%d_%H%M%S')}"
        # the writer thread owns the bag (sqlite3 is used from the thread that opened it)
        self._opened, self._ready, self.writer = threading.Event(), threading.Event(), None
        # in the bag under their names in this node's namespace (`/left/eha/...`)
        self.bag_name = {t: self.resolve_topic_name(contract.relative(t)) for t in topics}
        recorded = [(self.bag_name[t], msgtype_name(contract.TYPES[t])) for t in topics]
        self._writer = threading.Thread(target=self._writer_loop, name="writer", daemon=True,
                                        args=(Path(out), values["storage"], values["compress"], recorded))
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_MESSAGES)
        self._writer.start()
        self._opened.wait()
        if isinstance(self.writer, Exception):
            raise self.writer
        self.get_logger().info(f"recording {topics} into {self.writer.path} ({values['storage']})")
        self._subs = []  # (topic, handle, class, stamped): taken by the intake thread only
        # /clock is taken too (recorded or not): it says a lockstep plant runs, and dates the
        # unstamped messages and those stamped on the wall clock
        taken = [contract.CLOCK] * (contract.CLOCK not in topics) + topics
        # the ground truth too: what the plant does not send for a dropout is not waited for;
        # and the plants' statuses: whether one stopped, or still speaks (`cut_off`)
        taken += [t for t in (contract.INJECTED_FAULTS, contract.DIAGNOSTICS) if t not in topics]
        for topic in sorted(taken, key=lambda t: t != contract.CLOCK):  # /clock first in each round
            cls = contract.TYPES[topic]
            name = msgtype_name(cls)
            cls.__class__.__import_type_support__()  # as create_subscription does
            with self.handle:
                handle = _rclpy.Subscription(self.handle, cls, contract.relative(topic),
                                             contract.reader_qos(topic).get_c_qos_profile())
            self._subs.append((topic, handle, cls, name in STAMPED))
        tick_topics = [t for t in topics if t in contract.TICK_TOPICS]
        self.silences = Silences()
        self.receipt = Receipt(tick_topics, self.silences)
        self._states = [h for t, h, _, _ in self._subs if t in contract.STATE_TOPICS]
        # in the lockstep handshake only if it records a tick topic
        self._receipt_pub = contract.publisher(self, contract.RECORDED) \
            if tick_topics else None
        self.sequences = {t: Sequence() for t in topics if t not in contract.SHARED_TOPICS}
        self.untracked: set[str] = set()  # topics with several publishers: no sequence
        self.dropped = dict.fromkeys(topics, 0)  # queue full
        self.failed, self.lost_failed = "", 0  # why recording stopped; messages not written since
        self.intake_error = ""  # why taking messages stopped
        self._topics = set(topics)
        self.plant_ends: dict[str, int] = {}  # state topic's namespace -> a stopped plant's last tick (ns)
        self.stopped_plants: set[str] = set()  # namespaces whose plant said it stopped
        self.plants_heard: dict[str, float] = {}  # namespace -> monotonic time of its plant's status
        self.last_seen: dict[str, float] = {}  # tick topic -> monotonic time of its last message
        self._cut_at: dict[str, float] = {}  # tick topic -> when it was seen cut off (`cut_off`)
        # (sent ns, plant time ns) of each /clock, or of each state while no /clock has come
        self._clocks: collections.deque = collections.deque(maxlen=1000)
        self._clock_seen = False
        self.clock: str | None = None  # the plant's: "simulated" or "wall" (None: not yet seen)
        self._held: list[tuple[str, int | None, dict, bytes]] = []  # taken before it was seen
        self.refiled: dict[str, int] = {}  # per topic: stamped on the other clock, filed on the plant's
        # the intake thread takes the GIL within 0.5 ms (Python's default is 5 ms): an
        # unstamped message is filed on the clock when it arrives, not ticks later
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_S))
        self._stop = threading.Event()
        self._intake = threading.Thread(target=self._intake_loop, name="intake", daemon=True)
        self._intake.start()
        publish_status(self, self.status)
        refuse_changes(self)
        self.context.on_shutdown(self._stop_threads)
        self._ready.set()

    # --- intake thread ----------------------------------------------------------------

    def _intake_loop(self) -> None:
        try:
            ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self.context.handle)
            while not self._stop.is_set():
                ws.clear_entities()
                for _, handle, _, _ in self._subs:
                    ws.add_subscription(handle)
                ws.wait(50_000_000)  # 50 ms: the stop flag is seen that often
                self._take_all()
            self._take_all()  # what arrived before the stop goes into the bag too
            if self._held:  # no plant seen
                self._own_clock()
            self._put_stop()  # after the last message taken: the writer drains, then closes
        except Exception as exc:  # noqa: BLE001 - the thread must not end silently
            # what is queued is still written and the bag closed; no plant waits any more
            self.intake_error = f"{type(exc).__name__}: {exc}"
            for topic, *_ in self._held:  # held, not written: counted
                self.dropped[topic] += 1
            self._held = []
            if self._receipt_pub is not None:
                self._send_receipt(GONE_NS)
            self.get_logger().error(f"taking messages stopped: {self.intake_error}; the bag "
                                    "keeps what was taken, and is closed at the end")

    def _take_all(self) -> None:
        for topic, handle, cls, stamped in self._subs:
            while True:
                with handle:
                    taken = handle.take_message(cls, True)
                if taken is None:
                    break
                self._take(topic, handle, stamped, *taken)

    def _time_of(self, info: dict) -> int:
        """When a message was sent, on the plant's clock: the wall time it was sent, or on
        simulated time the last /clock (without one: state) sent before it (the first one
        for a message sent before it; not later for the time this thread waited)."""
        sent = info.get("source_timestamp") or time.time_ns()
        if self.clock == "wall":
            return sent
        for sent_clock, clock_ns in reversed(self._clocks):
            if sent_clock <= sent:
                return clock_ns
        return self._clocks[0][1] if self._clocks else 0

    def _file_time(self, stamp: int | None, info: dict) -> tuple[int, bool]:
        """(the message's time in the bag, whether it is refiled): its stamp where that is on
        the plant's clock, else (unstamped, or stamped on the other clock: refiled) when it was
        sent on that clock."""
        if stamp is not None and on_wall_clock(stamp, time.time_ns()) == (self.clock == "wall"):
            return stamp, False
        return self._time_of(info), stamp is not None

    def _file(self, topic: str, filed: tuple[int, bool], data: bytes) -> None:
        """Queue the message at its time in the bag, counting (and once saying) a refiled one."""
        t_ns, refiled = filed
        if refiled:
            self.refiled[topic] = self.refiled.get(topic, 0) + 1
            if self.refiled[topic] == 1:
                self.get_logger().warning(
                    f"{self.bag_name[topic]}: a message stamped on the "
                    f"{'simulated' if self.clock == 'wall' else 'wall'} clock, the plant's is "
                    f"the {self.clock} one: filed at the plant's time it was sent (stamp kept)")
        self._queue_message(topic, t_ns, data)

    def _see_clock(self, simulated: bool) -> None:
        """The plant's clock is seen: what was held is filed on it."""
        self.clock = "simulated" if simulated else "wall"
        held, self._held = self._held, []
        for topic, own, info, data in held:
            self._file(topic, self._file_time(own, info), data)

    def _own_clock(self) -> None:
        """No plant seen (by the end, or in a queue's worth of messages): this node's clock."""
        self._see_clock(bool(self.get_parameter("use_sim_time").value))

    def _take(self, topic: str, handle, stamped: bool, data: bytes, info: dict) -> None:
        own = stamp_ns(data) if stamped else None
        if topic == contract.CLOCK:
            if not self._clock_seen:  # the states dated the unstamped until now
                self._clock_seen = True
                self._clocks.clear()
            self._clocks.append((info.get("source_timestamp", 0), own))
        elif topic == contract.JOINT_STATES and not self._clock_seen:
            # without a /clock (a drive counting from its boot) the states are the clock
            self._clocks.append((info.get("source_timestamp", 0), own))
        elif topic == contract.INJECTED_FAULTS:
            self.silences.truth(*faults_of(deserialize_message(data, DiagnosticArray)))
        elif topic == contract.DIAGNOSTICS:
            self._plant_end(deserialize_message(data, DiagnosticArray))
        if self.clock is None and topic in (contract.CLOCK, contract.JOINT_STATES,
                                            contract.INJECTED_FAULTS):
            self._see_clock(not on_wall_clock(own, time.time_ns()))  # a plant's /clock, state or ground truth
        if topic not in self._topics:
            return
        if topic in self.receipt.held:
            self.last_seen[topic] = time.monotonic()
        filed = self._file_time(own, info) if self.clock else None
        seq = self.sequences.get(topic)
        if seq is not None:
            restarts = seq.restarts
            seq.see(info.get("publication_sequence_number"), own if own is not None else (
                filed[0] if filed else time.time_ns()))
            if seq.restarts > restarts and topic not in self.untracked and \
                    handle.get_publisher_count() > 1:  # several publishers: no one sequence
                self.untracked.add(topic)
        if stamped and self.receipt.is_repeat(topic, own, data):
            return
        if filed is None:
            self._held.append((topic, own, info, data))
            if len(self._held) >= QUEUE_MESSAGES:
                self._own_clock()
            return
        self._file(topic, filed, data)

    def _queue_message(self, topic: str, t_ns: int, data: bytes) -> None:
        try:
            self._queue.put_nowait((topic, t_ns, data))
        except queue.Full:  # the disk is behind: real time cannot wait, so it counts
            self.dropped[topic] += 1

    def _plant_end(self, msg) -> None:
        """A plant stopped at its stop_time says so on /diagnostics, a lockstep one with its
        last tick: what did not come of its tick topics by then was lost at the end (a recorder
        stalled through the end of a run sees no later message that shows the gap, and the
        publishers' repair need not come)."""
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if "state_topic" not in values:
                continue
            ns = namespace_of(values["state_topic"])
            self.plants_heard[ns] = time.monotonic()
            if values.get("clock_mode") == "lockstep":
                for t in [t for t in self._cut_at if namespace_of(self.bag_name[t]) == ns]:
                    del self._cut_at[t]
            if values.get("stopped") == "true":
                self.stopped_plants.add(ns)
                if values.get("clock_mode") == "lockstep":
                    self.plant_ends[ns] = round(float(values["sim_time_s"]) * 1e9)

    # --- writer thread ----------------------------------------------------------------

    def _writer_loop(self, path: Path, storage: str, compress: bool, topics) -> None:
        try:
            self.writer = BagWriter(path, storage, compress)
            for topic, msgtype in topics:
                self.writer.add_topic(topic, msgtype)
        except Exception as exc:  # noqa: BLE001 - raised by the constructor
            self.writer = exc
            return
        finally:
            self._opened.set()
        self._ready.wait()  # the node's set-up done
        try:
            self._write_all()
        except Exception as exc:  # noqa: BLE001 - the thread must not end silently
            self._fail(f"the bag writer stopped: {type(exc).__name__}: {exc}")
            return
        self._close()

    def _write_all(self) -> None:
        synced = sent_at = time.monotonic()
        since, sent = 0, None
        while True:
            try:
                item = self._queue.get(timeout=0.05)
            except queue.Empty:
                item = None
            if item is STOP:
                return
            if item is not None:
                self._write(*item)
                since += item[0] == contract.JOINT_STATES
            now = time.monotonic()
            holds = self.receipt.holds_before()
            # every RECEIPT_EVERY states, once caught up (at most every RECEIPT_CAUGHT_UP_S),
            # and at least every RECEIPT_IDLE_S while alive; none once recording stopped
            due = since >= RECEIPT_EVERY or self._queue.empty() and (
                holds != sent and now - sent_at > RECEIPT_CAUGHT_UP_S or now - sent_at > RECEIPT_IDLE_S)
            if due and self._receipt_pub is not None and not (self.failed or self.intake_error):
                if holds or all(h.get_publisher_count() for h in self._states):  # hello: matched
                    self._send_receipt(holds)
                    since, sent, sent_at = 0, holds, now
            if now - synced >= SYNC_PERIOD_S:
                synced = now
                self._sync()

    def _send_receipt(self, holds: int) -> None:
        try:
            self._receipt_pub.publish(contract.receipt_message(self.get_fully_qualified_name(), holds))
        except Exception:  # noqa: BLE001 - the context shut down under the thread: no plant to tell
            pass

    def _write(self, topic: str, t_ns: int, data) -> None:
        if self.failed:
            self.lost_failed += 1
            return
        try:
            self.writer.write(self.bag_name[topic], t_ns, data)
        except OSError as exc:
            self.lost_failed += 1
            self._fail(f"cannot write to {self.writer.path}: {exc}")
            return
        self.receipt.hold(topic, t_ns)

    def _fail(self, why: str) -> None:
        """Recording cannot go on (a full disk, a file size limit, a vanished drive, a thread
        that died): leave the file as it is, every complete chunk in it, and tell a lockstep
        plant not to wait; the node stays up."""
        if self.failed:
            return
        self.failed = why
        if self._receipt_pub is not None:
            self._send_receipt(GONE_NS)
        self.writer.abort()
        self.get_logger().error(f"{why}; recording stopped, the bag keeps its complete chunks "
                                f"(eha recover {self.writer.path})")

    def _sync(self) -> None:
        """Once a second: what is written goes from the OS to the disk (a power loss then
        costs at most the last second and the chunk being filled)."""
        if self.failed:
            return
        try:
            self.writer.sync()
        except OSError as exc:
            self._fail(f"cannot write to {self.writer.path}: {exc}")

    # --- losses and diagnostics -----------------------------------------------------

    def losses(self) -> dict[str, int]:
        """Messages not recorded per topic after its first one: missed on the way (by the
        sequence numbers), missed at the end of a lockstep run (a tick topic's ticks up to the
        stopped plant's last) and dropped by a full queue."""
        out = {}
        for topic, dropped in self.dropped.items():
            seq = self.sequences.get(topic)
            missed = seq.lost if seq is not None and topic not in self.untracked else 0
            if seq is not None and topic in contract.TICK_TOPICS:
                end = self.plant_ends.get(namespace_of(self.bag_name[topic]))
                missed += seq.unrepaired(end, self.receipt.tick_ns,
                                         lambda ns, t=topic: self.silences.silent(t, ns))
            if missed + dropped:
                out[self.bag_name[topic]] = missed + dropped
        return out

    def joined_after(self) -> dict[str, int]:
        """Messages sent on each topic before this recorder matched its publisher."""
        return {self.bag_name[t]: s.joined_after for t, s in self.sequences.items()
                if s.joined_after}

    def gap_spans(self) -> list[list]:
        """[topic, messages missed, stamp before (ns), stamp after (ns)] of each gap seen."""
        return [[self.bag_name[t], *g] for t, s in self.sequences.items()
                if t not in self.untracked for g in s.gaps]

    def cut_off(self) -> list[str]:
        """The tick topics (bag names) nothing has come of for CUT_OFF_S, nor of their plant's
        status, while their publisher is matched and the plant has not said it stopped: the
        middleware no longer delivers them (Fast DDS after a stall of this process), and the
        count of their losses is short by what never came. (A lockstep plant whose time
        stands still still sends its status.) A topic once cut off stays so until one of its
        messages comes, or a status of its plant in lockstep (time stood still): a real-time
        plant's stop or status heard meanwhile does not bring back what never came."""
        now = time.monotonic()

        def silent(topic: str, handle) -> bool:
            ns = namespace_of(self.bag_name[topic])
            if now - max(self.last_seen.get(topic, now), self.plants_heard.get(ns, 0.0)) <= CUT_OFF_S \
                    or ns in self.stopped_plants:
                return False
            try:
                return handle.get_publisher_count() > 0
            except Exception:  # noqa: BLE001 - the context shut down: no publisher to ask
                return False

        for t, h, _, _ in self._subs:
            if t in self.receipt.held and silent(t, h):
                self._cut_at.setdefault(t, now)
        for t, at in list(self._cut_at.items()):
            if self.last_seen.get(t, -math.inf) > at:  # delivered again
                del self._cut_at[t]
        return sorted(self.bag_name[t] for t in self._cut_at)

    def status(self) -> Status:
        lost, cut = self.losses(), self.cut_off()
        if self.failed or self.intake_error:
            level, message = ERROR, f"recording stopped: {self.failed or self.intake_error}"
        elif cut:
            level, message = WARN, (f"recording; nothing for over {CUT_OFF_S:g} s of {', '.join(cut)} "
                                    "nor of its plant's status, its publisher matched: not "
                                    "delivered, and what was lost not counted")
        elif lost:
            level, message = WARN, f"recording; {sum(lost.values())} messages lost: " + ", ".join(
                f"{t} {n}" for t, n in lost.items())
        else:
            level, message = OK, "recording"
        mcap = list(self.writer.path.glob("*.mcap"))
        return level, message, {
            "output": str(self.writer.path), "written_count": sum(self.writer.counts.values()),
            "written": json.dumps(dict(self.writer.counts)),
            "lost_count": sum(lost.values()) + self.lost_failed,
            "lost": json.dumps(lost), "joined_after": json.dumps(self.joined_after()),
            "repeats_skipped_count": sum(self.receipt.repeats.values()), "queue": self._queue.qsize(),
            "loss_not_counted_on": ",".join(sorted(self.bag_name[t] for t in self.untracked)) or "none",
            "cut_off": ",".join(cut) or "none",
            "topics": len(self.writer.counts), "clock": self.clock or "not yet",
            "refiled": json.dumps({self.bag_name[t]: n for t, n in dict(self.refiled).items()}),
            "bytes_on_disk": sum(f.stat().st_size for f in mcap) if mcap else "n/a (sqlite3)"}

    def _stop_threads(self) -> None:
        """End intake, then the writer once it has written what was taken (the bag closed).
        Also when the context shuts down with the node not destroyed: no thread outlives it."""
        self._ready.set()
        self._stop.set()
        self._intake.join(timeout=10.0)
        if self.intake_error or self._intake.is_alive():  # no STOP from intake
            self._put_stop()
        self._writer.join(timeout=30.0)

    def _put_stop(self) -> None:
        """STOP behind everything queued, while a writer is there to take it."""
        while self._writer.is_alive():
            try:
                self._queue.put(STOP, timeout=0.1)
                return
            except queue.Full:
                pass

    def destroy_node(self) -> None:
        self._stop_threads()
        if self._receipt_pub is not None:  # gone: no plant waits for it any more
            self._send_receipt(GONE_NS)
        for _, handle, _, _ in self._subs:
            handle.destroy_when_not_in_use()
        super().destroy_node()

    def _close(self) -> None:
        """The writer thread, at the end: the losses into metadata.yaml, the bag closed."""
        if not self.failed:
            for key, value in (("lost_messages", self.losses()), ("lost_spans", self.gap_spans()),
                               ("joined_after", self.joined_after()),
                               ("refiled", {self.bag_name[t]: n for t, n in self.refiled.items()}),
                               ("repeats_skipped", {self.bag_name[t]: n for t, n
                                                    in self.receipt.repeats.items()}),
                               ("loss_not_counted_on", sorted(self.bag_name[t] for t in self.untracked)),
                               ("cut_off", self.cut_off())):
                self.writer.set_custom_data(f"eha.{key}", json.dumps(value))
            try:
                self.writer.close()
                lost = self.losses()
                log = self.get_logger().warning if lost else self.get_logger().info
                log(f"bag closed: {self.writer.path} {self.writer.counts}; lost {lost or 'none'}")
            except OSError as exc:
                self._fail(f"cannot close {self.writer.path}: {exc}")


def main(args=None) -> int:
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
