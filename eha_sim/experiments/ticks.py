"""The tick grid of a recorded run: stamps in integer nanoseconds, from any epoch, placed on ticks.

A drive stamps each sample with its own clock (a wall clock at 1.7e9 s, or simulated time from
0); seconds as a float64 keep only 0.24 us at that epoch, so all arithmetic here is in integer
nanoseconds from the first stamp. The tick period is the one given, or the median step between
stamps refined by a straight line through them; each stamp goes to the nearest tick of that
grid, and one farther than JITTER of a tick from it is refused as jitter (a hole in the ticks is
a gap, which the readers say apart).
"""

from __future__ import annotations

import numpy as np

JITTER = 0.25  # of a tick: how far a stamp may lie from its tick's time and still be placed on it


class GridError(ValueError):
    """Stamps that cannot be placed on a tick grid: the message says where and by how much."""


def tick_period(stamps_ns) -> int:
    """The tick period (ns) of sorted stamps: the median step, then the slope of a straight
    line through the stamps against their ticks, each counted from the one before (jitter
    averages out, holes do not matter)."""
    s = np.asarray(stamps_ns, dtype=np.int64)
    if len(s) < 2:
        raise GridError("fewer than two stamps: no tick period")
    step = int(np.median(np.diff(s)))
    if step <= 0:
        raise GridError("stamps that do not advance: no tick period")
    rel = s - s[0]
    k = np.concatenate([[0], np.cumsum(np.round(np.diff(s) / step))])  # step by step: a median
    if k[-1] > 0:  # a few % off would misplace the far ticks if they were rounded against it
        step = round(float(np.dot(k - k.mean(), rel - rel.mean()) / np.dot(k - k.mean(), k - k.mean())))
    return step


def on_grid(stamps_ns, t0_ns: int, period_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """(the nearest tick from t0_ns of each stamp, its offset from that tick's time in ns)."""
    rel = np.asarray(stamps_ns, dtype=np.int64) - np.int64(t0_ns)
    ticks = np.round(rel / period_ns).astype(np.int64)
    return ticks, rel - ticks * np.int64(period_ns)


def place(stamps_ns, t0_ns: int, period_ns: int, what: str = "a stamp") -> np.ndarray:
    """The tick (from t0_ns) of each stamp; GridError for one farther than JITTER of a tick
    from its tick's time, saying which, where and how far."""
    ticks, off = on_grid(stamps_ns, t0_ns, period_ns)
    bad = np.abs(off) > JITTER * period_ns
    if bad.any():
        i = int(np.argmax(bad))
        rel = ticks[i] * period_ns + off[i]
        raise GridError(f"{what} {off[i] * 1e-3:+.0f} us off its tick at {rel * 1e-9:.6f} s "
                        f"into the record: jitter beyond the {JITTER:.0%} of a "
                        f"{period_ns * 1e-6:g} ms tick that is placed on the grid "
                        f"({int(bad.sum())} such stamps)")
    return ticks


def gaps(ticks) -> list[tuple[int, int]]:
    """(last tick before, first tick after) of every hole in sorted ticks."""
    t = np.asarray(ticks, dtype=np.int64)
    at = np.nonzero(np.diff(t) > 1)[0]
    return [(int(t[i]), int(t[i + 1])) for i in at]
