"""ROS 2 node `eha_bag_player`: publishes a bag's messages with their original timing.

Like `ros2 bag play`: `rate` scales the timing, `clock` > 0 publishes /clock from the bag's
time at that frequency (Hz), `topics` selects (empty: all), `remap` renames (`old:=new`),
`start_offset` skips the first seconds, `loop` starts again at the end. As in rosbag2 the
/clock frequency is of wall time (at rate 2, /clock at 50 Hz steps 40 ms of bag time). Messages are
published as they are stored (serialized), stamps untouched, streamed from disk (memory stays
flat however long the bag). A jump between simulated time and the wall clock (a bag filed on
two clocks) is played through without waiting, with a WARN.

Timing follows the node's clock: on the wall clock by default; with use_sim_time it follows
the /clock of a running lockstep plant, so a recorded setpoint stream lands on the ticks it
was recorded at (to the plant's /clock period); rate and loop do not apply then. When the
bag is played out (and loop is off) `finished` turns true and the node logs it; the
`bag_player` command then exits, as `ros2 bag play` does (status 1 if the bag broke on the way).
"""

from __future__ import annotations

import importlib
import queue
import sys
import threading
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from eha_msgs_py import contract
from eha_msgs_py.diagnostics import ERROR, OK, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import declare_section, refuse_changes
from eha_msgs_py.start_gate import StartGate
from eha_sim.bags.io import bag_index, check_recorded, read_raw
from eha_sim.errors import BagError, ParameterError
from eha_sim.model.params import node_section, texts
from eha_sim.model.rules import check_rules, integer, is_bool, number, strings

RULES = {
    "bag": (lambda x: isinstance(x, str) and x != "", "a bag folder (-p bag:=path)"),
    "rate": (number(lambda x: x > 0), "> 0"),
    "clock": (number(lambda x: 0 <= x <= 1000), "0 to 1000 Hz (0 = no /clock)"),
    "start_offset": (number(lambda x: x >= 0), ">= 0 s"),
    "loop": (is_bool, "true or false"),
    "wait_for_subscribers": (integer(0), "an integer >= 0"),
    "topics": (strings(), "a list of topic names"),
    "remap": (strings(), 'a list of "/old:=/new"'),
}
END_GRACE_S = 0.5  # the command exits this long after the last message
END, LOOP = object(), object()  # the end of the bag; the end of one pass of a loop
READ_AHEAD = 10_000  # messages read ahead of playback (about 2 s of the full contract at 1 kHz)
START_HOLD_S = 0.25  # wait_for_subscribers: the count must hold this long before playing
EPOCH_NS = 10**18  # a stamp from here on (2001-09-09) is of a wall clock; simulated time counts from 0


def message_class(msgtype: str):
    """The generated class of `pkg/msg/Name`."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def parse_remaps(remap: list[str]) -> dict[str, str]:
    out = {}
    for item in remap:
        old, sep, new = item.partition(":=")
        if not sep or not old.startswith("/") or not new.startswith("/"):
            raise ParameterError(f"remap={item!r}: must be /old:=/new")
        out[old] = new
    return out


class PlayerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_bag_player", **kwargs)
        v, self.unknown_parameters = declare_section(
            self, *node_section("eha_bag_player"), texts(RULES), read_only=True)
        check_rules(v, RULES)
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        if self.sim_time and v["clock"]:
            raise ParameterError(f"clock={v['clock']!r}: must be 0 with use_sim_time (the running "
                                 "plant's /clock sets the time; a second /clock would move it back)")
        self.rate, self.loop, self.bag = float(v["rate"]), v["loop"], v["bag"]
        self.need = v["wait_for_subscribers"]
        self.remaps = parse_remaps(list(v["remap"]))
        topics, first_ns = bag_index(self.bag)
        check_recorded(self.bag)
        missing = [t for t in v["topics"] if t not in topics]
        if missing:
            raise BagError(f"{self.bag}: no topic {missing}; it has {sorted(topics)}")
        self.topics = list(v["topics"]) or list(topics)
        self.bag_messages = sum(topics[t][1] for t in self.topics)
        if not self.bag_messages:
            raise BagError(f"{self.bag}: no messages on {sorted(self.topics)}")
        self._bag_t0 = first_ns + round(v["start_offset"] * 1e9)  # as ros2 bag play: the bag's start
        self._pubs = {}
        for topic in self.topics:
            name = self.remaps.get(topic, topic)
            if name not in self._pubs:
                self._pubs[name] = self.create_publisher(message_class(topics[topic][0]), name, contract.QOS)
        # with use_sim_time the plant's /clock sets the pace and the bag is played once
        given = {"rate": self.rate != 1.0, "loop": self.loop}
        self.ignored = [k for k, on in given.items() if on and self.sim_time]
        if self.ignored:
            self.get_logger().warning(f"use_sim_time: the plant's /clock sets the pace; "
                                      f"{' and '.join(self.ignored)} ignored (played once)")
        self._clock_pub = self.create_publisher(Clock, contract.CLOCK, contract.QOS) if v["clock"] else None
        self._next = None  # the next message to publish, read ahead of its time
        self._at = 0  # bag time of the last message published (ns after the start)
        self._skipped = 0  # bag time jumped over by then (a bag on two clocks)
        self.error = ""
        self._start = None
        self.finished = False
        self.finished_at = 0.0  # monotonic s
        self.published = self.loops = 0
        self._gate, self._checked = StartGate(START_HOLD_S), 0.0
        self._queue: queue.Queue = queue.Queue(maxsize=READ_AHEAD)
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_ahead, daemon=True)
        self._reader.start()
        publish_status(self, self.status)
        refuse_changes(self)
        pace = "on the plant's /clock" if self.sim_time else f"at {self.rate:g}x" + (
            ", looping" if self.loop else "")
        clock = f", /clock at {v['clock']:g} Hz" if v["clock"] else ""
        self.get_logger().info(
            f"playing {self.bag_messages} messages of {self.bag} on {sorted(self._pubs)} {pace}"
            f"{clock}; starts once each topic has {self.need} subscriber(s)")
        self._timer = self.create_timer(1e-3, self._play)
        if self._clock_pub is not None:
            self.create_timer(1.0 / v["clock"], self._publish_clock)

    def _elapsed_ns(self) -> int:
        """Bag time since t0 that is due now: on the simulated clock the bag's own times
        (so messages land on the ticks they were recorded at), on the wall clock the time
        since the first call, scaled by rate."""
        now = self.get_clock().now().nanoseconds
        if self.sim_time:
            self._start = self._bag_t0
            return now - self._bag_t0
        if self._start is None:
            self._start = now
        return round((now - self._start) * self.rate)

    def _subscribed(self) -> bool:
        """Every played topic has `wait_for_subscribers` subscribers, held for START_HOLD_S
        (counted every 50 ms while waiting)."""
        now = time.monotonic()
        if not self.need or now - self._checked < 0.05:
            return not self.need
        self._checked = now
        return self._gate.open(all(p.get_subscription_count() >= self.need
                                   for p in self._pubs.values()))

    def _read_ahead(self) -> None:
        """The reader thread: the messages to play, READ_AHEAD ahead of playback, so the
        executor never waits for a chunk to be read and decompressed (a few ms each); LOOP
        between the passes of a loop, END after the last, the error if the bag breaks."""
        try:
            while not self._stop.is_set():
                last, skipped = self._bag_t0, 0  # ns jumped over
                for topic, _, ns, data in read_raw(self.bag, self.topics, start=self._bag_t0):
                    if (ns >= EPOCH_NS) != (last >= EPOCH_NS):
                        # messages filed on two clocks: played on, not waited for
                        skipped += ns - last
                        self.get_logger().warning(
                            f"{topic}: the bag's time jumps {(ns - last) * 1e-9:.0f} s at "
                            f"{(last - self._bag_t0) * 1e-9:.3f} s into it (filed on two "
                            "clocks): played on without waiting")
                    last = ns
                    if not self._put((self.remaps.get(topic, topic), data, ns - self._bag_t0,
                                      skipped)):
                        return
                if not (self.loop and not self.sim_time and self._put(LOOP)):
                    break
            self._put(END)
        except Exception as exc:  # noqa: BLE001 - whatever breaks the reading ends playback
            self._put(exc if isinstance(exc, BagError) else BagError(f"{self.bag}: {exc!r}"))

    def _put(self, item) -> bool:
        """Queue `item` unless the node is being destroyed (then False)."""
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                pass
        return False

    def _play(self) -> None:
        if self.finished or (self._start is None and not self._subscribed()):
            return
        due = self._elapsed_ns()
        while True:
            if self._next is None:
                try:
                    self._next = self._queue.get_nowait()
                except queue.Empty:  # the reader is behind: the rest at the next call
                    return
            if self._next is LOOP:  # the next pass starts its clock at the next call
                self._next, self._start = None, None
                self.loops += 1
                return
            if self._next is END or isinstance(self._next, BagError) or \
                    self._next[2] - self._next[3] > due:
                break
            topic, data, self._at, self._skipped = self._next
            self._pubs[topic].publish(data)
            self.published += 1
            self._next = None
        if isinstance(self._next, BagError):  # damaged further in than the start could see
            self.error = str(self._next)
            self.get_logger().error(f"playback stopped after {self.published} messages: {self.error}")
        elif self._next is not END:
            return
        else:
            self.get_logger().info(f"played {self.published} messages")
        self.finished = True
        self.finished_at = time.monotonic()
        self._timer.cancel()

    def status(self) -> Status:
        if self.error:
            level, message = ERROR, f"stopped: {self.error}"
        else:
            level, message = OK, "finished" if self.finished else "playing" \
                if self._start is not None else f"waiting for {self.need} subscriber(s) on each topic"
        return level, message, {
            "bag": self.bag, "published_count": self.published, "bag_messages": self.bag_messages,
            "bag_time_s": f"{self._at * 1e-9:.3f}", "loops": self.loops,
            "ignored": ", ".join(self.ignored) or "none"}

    def destroy_node(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2.0)
        super().destroy_node()

    def _publish_clock(self) -> None:
        if not self.finished and self._start is not None:
            now_s = (self._bag_t0 + self._skipped + self._elapsed_ns()) * 1e-9
            self._clock_pub.publish(Clock(clock=contract.to_stamp(now_s)))


def played_out(node: PlayerNode) -> int | None:
    """The command ends as `ros2 bag play` does: END_GRACE_S after the last message (so it is
    delivered), status 0, or 1 if the bag broke on the way; a loop plays on."""
    if node.finished and time.monotonic() - node.finished_at > END_GRACE_S:
        return 1 if node.error else 0
    return None


def main(args=None) -> int:
    return run_node(PlayerNode, args, until=played_out)


if __name__ == "__main__":
    sys.exit(main())
