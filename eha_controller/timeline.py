"""Which plant states the controller acts on, judged by their stamps alone.

A plant's states come one tick apart (lockstep: exactly; real time: about, a late tick a few
apart). A state stamped back in time is a restarted plant, or a stray message (`ros2 topic
pub` with stamp 0, a bag played into the graph); one stamped far ahead is a stray message too,
or a plant back after a long stall. Neither is acted on alone: it is held, and only when the
next state continues its timeline (within JUMP_NS) is it a new run (the controller resets its
integral and filter and follows it); otherwise it is dropped and the loop goes on untouched.
A lockstep plant sends an unanswered tick again, so a restart costs one republish period.
(The publisher's id would tell it at once, but the EventsExecutor passes no message info.)
"""

from __future__ import annotations

JUMP_NS = 1_000_000_000  # a state more than this after the last is held like one back in time
STALE_NS = 20_000_000  # twice the plant's default command_timeout
WALL_CLOCK_NS = 3600 * 10**9  # a stamp within this of the wall clock is on it


def on_wall_clock(stamp_ns: int, now_ns: int) -> bool:
    """A stamp within WALL_CLOCK_NS of the wall clock's now is of it (else simulated time)."""
    return abs(now_ns - stamp_ns) < WALL_CLOCK_NS


def stale(stamp_ns: int, now_ns: int) -> bool:
    """A state stamped on the wall clock (a real-time plant) that arrives more than STALE_NS
    after its stamp: the plant has moved on (a controller back from a stall answers the newest
    state over the ticks it missed, not a backlog that the plant would apply in turn). States
    on simulated time (lockstep, a replayed bag) are never stale."""
    return STALE_NS < now_ns - stamp_ns < WALL_CLOCK_NS


class Timeline:
    def __init__(self, jump_ns: int = JUMP_NS) -> None:
        self.jump_ns = jump_ns
        self.last: int | None = None  # the stamp of the last state acted on
        self.held: int | None = None  # a state off the timeline, waiting for a second one

    def judge(self, ns: int) -> str:
        """'next' (act on it), 'repeat' (the last one again), 'new' (the first state, or a
        new run confirmed: reset, then act on it) or 'held' (not acted on)."""
        last = self.last
        if last is not None and ns == last:
            return "repeat"
        if last is not None and last < ns <= last + self.jump_ns:
            self.last, self.held = ns, None
            return "next"
        if last is None or (self.held is not None and self.held <= ns <= self.held + self.jump_ns):
            self.last, self.held = ns, None
            return "new"
        self.held = ns
        return "held"

    def reset(self) -> None:
        self.last = self.held = None
