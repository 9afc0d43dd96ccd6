"""The real-time tick timing of the plant, without ROS: a deadline every dt of wall time (on a
grid from the start), slept to SPIN_S before it and then spun (sleep alone wakes up ~0.1 ms
late), with the statistics of the tick periods and the overruns (periods over twice dt)."""

from __future__ import annotations

import math
import os
import time

import numpy as np

SPIN_S = 2e-4  # busy-wait this long before each tick's deadline
PERIOD_WINDOW = 10_000  # tick periods kept for the statistics
LATE_WINDOW = 1_000  # the plant is late while more than LATE_SHARE of these last ticks were
LATE_SHARE = 0.01  # (a 2-vCPU VM's bare 1 kHz loop overruns 0.02-0.6 % of its ticks)
RT_PRIORITY = 50  # SCHED_FIFO priority of the tick thread, where allowed
RESYNC_TICKS = 10  # a tick this far behind its deadline resynchronises instead of bursting


def realtime_priority(tid: int, priority: int = RT_PRIORITY) -> bool:
    """SCHED_FIFO for a thread where allowed (root or CAP_SYS_NICE); False elsewhere."""
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


class Ticker:
    def __init__(self, dt: float, clock=time.perf_counter, sleep=time.sleep) -> None:
        self.dt, self._clock, self._sleep = dt, clock, sleep
        self.overruns = 0  # since the start
        self._periods = np.zeros(PERIOD_WINDOW)  # ring of the last tick periods (s)
        self._n = 0
        self._next: float | None = None
        self._last: float | None = None

    def wait(self) -> float:
        """Return at the next tick's deadline, with how late (s) after it. A tick hopelessly
        behind (RESYNC_TICKS dt) skips the deadlines it missed instead of bursting through
        them; the deadlines stay on their grid (start + k dt), so a tick's deadline is its
        time on the wall clock, and a skipped one a hole."""
        if self._next is None:
            self._next = self._clock()
        self._next += self.dt
        delay = self._next - self._clock() - SPIN_S
        if delay > 0:
            self._sleep(delay)
        while self._clock() < self._next:
            pass
        now = self._clock()
        if self._last is not None:
            self._periods[self._n % PERIOD_WINDOW] = now - self._last
            self._n += 1
            self.overruns += now - self._last > 2 * self.dt
        self._last = now
        late = now - self._next
        if late > RESYNC_TICKS * self.dt:
            self._next += math.floor(late / self.dt) * self.dt
        return late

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
