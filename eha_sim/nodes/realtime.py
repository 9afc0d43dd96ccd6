"""The real-time tick timing of the plant, without ROS: a deadline every dt of wall time (on a
grid from the start), slept to SPIN_S before it and then spun (sleep alone wakes up ~0.1 ms
late), with the statistics of the tick periods and the overruns (periods over twice dt); and
the stamps of the ticks on the node's clock, on that grid (`GridStamps`)."""

from __future__ import annotations

import math
import time

import numpy as np

SPIN_S = 2e-4  # busy-wait this long before each tick's deadline
PERIOD_WINDOW = 10_000  # tick periods kept for the statistics
LATE_WINDOW = 1_000  # the plant is late while more than LATE_SHARE of these last ticks were
LATE_SHARE = 0.01  # (a 2-vCPU VM's bare 1 kHz loop overruns 0.02-0.6 % of its ticks)
RESYNC_TICKS = 10  # a tick this far behind its deadline resynchronises instead of bursting
READING_S = 2e-4  # a clock reading that took longer (the thread held meanwhile) is not used
CLOCK_STEP_NS = 10_000_000  # the node's clock this far off the tick grid twice running: stepped


class Ticker:
    def __init__(self, dt: float, clock=time.perf_counter, sleep=time.sleep) -> None:
        self.dt, self._clock, self._sleep = dt, clock, sleep
        self.overruns = 0  # since the start
        self._periods = np.zeros(PERIOD_WINDOW)  # ring of the last tick periods (s)
        self._n = 0
        self._start: float | None = None
        self.index = 0  # the deadline waited for last: start + index dt
        self._skip = 0  # deadlines the next wait skips
        self.deadline = 0.0  # its time on the clock
        self._last: float | None = None

    def wait(self) -> float:
        """Return at the next tick's deadline, with how late (s) after it. A tick hopelessly
        behind (RESYNC_TICKS dt) skips the deadlines it missed instead of bursting through
        them; the deadlines stay on their grid (start + k dt), so a tick's deadline is its
        time on the wall clock, and a skipped one a hole."""
        if self._start is None:
            self._start = self._clock()
        self.index += 1 + self._skip
        self.deadline = self._start + self.index * self.dt
        delay = self.deadline - self._clock() - SPIN_S
        if delay > 0:
            self._sleep(delay)
        while self._clock() < self.deadline:
            pass
        now = self._clock()
        if self._last is not None:
            self._periods[self._n % PERIOD_WINDOW] = now - self._last
            self._n += 1
            self.overruns += now - self._last > 2 * self.dt
        self._last = now
        late = now - self.deadline
        self._skip = math.floor(late / self.dt) if late > RESYNC_TICKS * self.dt else 0
        return late

    def since_deadline(self) -> float:
        """How long (s) ago the last deadline was."""
        return self._clock() - self.deadline

    def late(self) -> bool:
        """More than LATE_SHARE of the last LATE_WINDOW tick periods were overruns."""
        n = min(self._n, LATE_WINDOW)
        idx = (self._n - 1 - np.arange(n)) % PERIOD_WINDOW
        return int(np.count_nonzero(self._periods[idx] > 2 * self.dt)) > LATE_SHARE * LATE_WINDOW

    def stats(self) -> dict[str, float]:
        """Tick period statistics in ms (mean, p99, max, overruns) over the last
        PERIOD_WINDOW ticks."""
        p = self._periods[:min(self._n, PERIOD_WINDOW)] * 1e3
        if len(p) == 0:
            return {"mean_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "overruns": 0}
        return {"mean_ms": float(p.mean()), "p99_ms": float(np.percentile(p, 99)),
                "max_ms": float(p.max()), "overruns": int(np.count_nonzero(p > 2e3 * self.dt))}


class GridStamps:
    """The stamp (ns, the node's clock) of each deadline of a Ticker: origin + index dt, the
    origin from the node's clock at the first tick, so every stamp is on one grid however late
    a tick runs. The readings of the node's clock given are taken between two of the ticker's
    (None where those lie READING_S apart: the thread was held); two running CLOCK_STEP_NS off
    the grid, alike, are a stepped clock (NTP, a user's `date`): the grid moves to it and
    `stamp` says by how much."""

    def __init__(self, dt: float) -> None:
        self.dt_ns = round(dt * 1e9)
        self.origin_ns: int | None = None
        self._off: int | None = None  # the last reading's offset from the grid, if a step's

    def stamp(self, index: int, seen_ns: int | None) -> tuple[int, int]:
        """(the stamp of deadline `index`, the step (ns) the grid moved by, 0 if none), for
        the node's clock reading `seen_ns` at that deadline (None: none to go by)."""
        step = 0
        if self.origin_ns is None:
            self.origin_ns = (seen_ns if seen_ns is not None else 0) - index * self.dt_ns
        elif seen_ns is not None:
            off = seen_ns - (self.origin_ns + index * self.dt_ns)
            if abs(off) < CLOCK_STEP_NS:
                self._off = None
            elif self._off is not None and abs(off - self._off) < CLOCK_STEP_NS:
                step, self._off = off, None
                self.origin_ns += off
            else:
                self._off = off
        return self.origin_ns + index * self.dt_ns, step
