"""The recording handshake of the lockstep loop, both sides, as pure state (no rclpy).

A recorder (the bag_recorder, the probe of `eha ros`) says on /eha/recorded which ticks it
holds: `time_ref` = "every tick stamped before this time is written", `source` = its node's
full name. Zero means "here, nothing held yet"; the end of time means "gone, do not wait".
The plant publishes tick k only while every recorder it knows holds tick k - WINDOW (tick 0:
until each holds tick 0, which it sends again until they do). WINDOW is below the history
depth of every publisher and reader of the contract, so a recorder that stalls makes simulated
time wait before any sample could be pushed out of a history: nothing is dropped, and nothing
is sent twice but the waiting tick (which `Receipt` filters out). A recorder silent for longer
than the plant's `recorder_timeout` is dropped from the handshake and reported.

`Sequence` counts what a reader missed from the DDS publication sequence numbers of one
publisher: the only way to see a lost message of an unstamped topic, or of a real-time run.
"""

from __future__ import annotations

import math
import time

from .dropouts import Silences

WINDOW = 50  # ticks a recorder may lag; below the contract's history depth of 100
GONE_NS = (2**31 - 1) * 1_000_000_000  # "holds everything": a recorder that left


class Receipt:
    """A recorder's side: the last stamp held per tick topic, and repeats filtered out."""

    def __init__(self, tick_topics, silences: Silences | None = None) -> None:
        self.held: dict[str, int] = {t: -1 for t in tick_topics}
        self.silences = silences  # the plant's dropouts: topics it does not send for a while
        self.tick_ns: int | None = None  # the shortest step between two stamps of a topic
        self._recent: dict[str, dict[int, bytes]] = {}
        self.repeats: dict[str, int] = {}  # per topic

    def is_repeat(self, topic: str, t_ns: int, data: bytes) -> bool:
        """A message equal to one of the last 256 of its topic with the same stamp: a tick
        sent again to a late joiner, or an answer repeated (counted, not recorded)."""
        recent = self._recent.setdefault(topic, {})
        if recent.get(t_ns) == data:
            self.repeats[topic] = self.repeats.get(topic, 0) + 1
            return True
        recent[t_ns] = bytes(data)
        if len(recent) > 256:
            del recent[next(iter(recent))]
        return False

    def hold(self, topic: str, t_ns: int) -> None:
        last = self.held.get(topic)
        if last is not None and t_ns > last:
            if last >= 0 and (self.tick_ns is None or t_ns - last < self.tick_ns):
                self.tick_ns = t_ns - last
            self.held[topic] = t_ns

    def holds_before(self) -> int:
        """Every tick stamped before this (ns) is held on every tick topic (the latest of
        each topic, that is: a tick lost on the way is not waited for; a topic whose next
        tick the plant does not send for a dropout holds up to the dropout's end, one silent
        for good as far as the latest topic); 0 = none yet."""
        if not self.held:
            return GONE_NS
        latest = max(self.held.values())
        return int(min(min(max(h, latest) if e == math.inf else e for h, e in (
            (h, self._held(t, h)) for t, h in self.held.items())) + 1, GONE_NS - 1))

    def _held(self, topic: str, held: int) -> float:
        if self.silences is None or not self.silences.spans:
            return held
        due = 0 if held < 0 else held + (self.tick_ns or 1)  # its next tick (tick 0: at 0)
        end = self.silences.silent_until(topic, due)
        return held if end == due else end - 1


class Sequence:
    """Messages missed on one topic, from the publication sequence numbers of its publisher
    (1, 2, 3, ... from the publisher's start): `joined_after` were sent before this reader
    matched, `lost` went missing after its first message, with the stamps around each gap."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.last_ns = 0
        self.joined_after = self.lost = self.restarts = 0
        self.gaps: list[tuple[int, int, int]] = []  # (missed, stamp before, stamp after)

    def see(self, seq: int | None, t_ns: int) -> int:
        """The messages missed just before this one (0 when none)."""
        missed = 0
        if seq is None or seq <= 0:  # the middleware gives no numbers
            return 0
        if self.last is None or seq <= self.last:
            if self.last is not None:  # numbers start again: a new publisher (a restart)
                self.restarts += 1
            self.joined_after += seq - 1 if self.last is None else 0
        elif seq > self.last + 1:
            missed = seq - self.last - 1
            self.lost += missed
            if len(self.gaps) < 100:
                self.gaps.append((missed, self.last_ns, t_ns))
        self.last, self.last_ns = seq, t_ns
        return missed

    def unrepaired(self, end_ns: int | None, tick_ns: int | None, silent=None) -> int:
        """The ticks up to `end_ns` (the last tick its publisher sent, ns) after the last one
        seen: missed at the end of a run, where no later message shows the gap (but for the
        ticks `silent(ns)` says the publisher did not send: a sensor dropout to the end)."""
        if end_ns is None or not tick_ns or self.last is None or end_ns <= self.last_ns:
            return 0
        ticks = range(self.last_ns + tick_ns, end_ns + tick_ns // 2, tick_ns)
        return sum(1 for t in ticks if silent is None or not silent(t))


class RecorderTable:
    """The plant's side: the recorders it knows, what each holds, whom it waits for."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.holds: dict[str, int] = {}  # name -> holds every tick before this (ns)
        self.heard: dict[str, float] = {}  # name -> monotonic time it last held more
        self.dropped: dict[str, int] = {}  # name -> tick (ns) it was dropped at

    def receipt(self, name: str, holds_before_ns: int) -> None:
        if holds_before_ns >= GONE_NS:
            self.holds.pop(name, None)
            self.heard.pop(name, None)
            return
        # heard = since when it last moved on: a recorder that only repeats what it holds (its
        # intake stuck) is as gone as a silent one (one dropped and back stays in `dropped`)
        if name not in self.holds or holds_before_ns > self.holds[name]:
            self.heard[name] = time.monotonic()
        self.holds[name] = max(holds_before_ns, self.holds.get(name, 0))

    def waiting_for(self, tick: int, dt_ns: int) -> list[str]:
        """The recorders that do not hold tick max(0, tick - WINDOW) yet."""
        need = max(0, tick - WINDOW) * dt_ns
        return [n for n, held in self.holds.items() if held <= need]

    def fresh(self) -> list[str]:
        """The recorders that hold nothing yet (they need the waiting tick sent again)."""
        return [n for n, held in self.holds.items() if held == 0]

    def drop_silent(self, names: list[str], tick_ns: int) -> list[str]:
        """Of `names` (waited for), those that held nothing more for longer than the timeout
        (silent, or repeating the same receipt): dropped."""
        now = time.monotonic()
        gone = [n for n in names if now - self.heard[n] > self.timeout_s]
        for n in gone:
            self.holds.pop(n)
            self.heard.pop(n)
            self.dropped[n] = tick_ns
        return gone
