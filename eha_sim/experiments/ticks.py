"""The tick grid of a recorded run: stamps in integer nanoseconds, from any epoch, placed on ticks.

A drive stamps each sample with its own clock (a wall clock at 1.7e9 s, or simulated time from
0); seconds as a float64 keep only 0.24 us at that epoch, so all arithmetic here is in integer
nanoseconds from the first stamp. The tick period is the one given, or the median step between
stamps refined by a straight line through them; the grid's tick 0 is the first stamp's, moved
to put the median stamp on its tick (`anchor`: a jittered first stamp does not shift the grid
under the others); each stamp goes to the nearest tick of that grid, and one farther than
JITTER of a tick from it is refused as jitter (a hole in the ticks is a gap, which the readers
say apart).
"""

from __future__ import annotations

import numpy as np

from eha_sim.errors import GridError

JITTER = 0.25  # of a tick: how far a stamp may lie from its tick's time and still be placed on it
OFF_GRID = 0.05  # of the stamps, at most, off their ticks where holes are read (`place_holes`)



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


def anchor(stamps_ns, period_ns: int) -> int:
    """The time (ns) of the tick grid's tick 0, the first stamp's tick: the first stamp moved
    by the median offset of all stamps from the grid through it."""
    s = np.asarray(stamps_ns, dtype=np.int64)
    _, off = on_grid(s, int(s[0]), period_ns)
    return int(s[0]) + round(float(np.median(off)))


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


def place_holes(stamps_ns, t0_ns: int, period_ns: int, what: str = "a stamp") -> np.ndarray:
    """The tick (from t0_ns) of each stamp, as the fit reads a record with holes: a stamp
    farther than JITTER from its tick's time is late for the tick before it (a real-time loop
    publishes late, never early) and placed there if no stamp is on that tick; -1 for a stamp
    whose tick another one has. GridError (as `place`) if more than OFF_GRID of them are off
    their ticks: jitter, not a loop's late ticks."""
    ticks, off = on_grid(stamps_ns, t0_ns, period_ns)
    late = np.abs(off) > JITTER * period_ns
    if late.mean() > OFF_GRID:
        place(stamps_ns, t0_ns, period_ns, what)  # raises, saying where and how far
    ticks = np.where(late, ticks - (off < 0), ticks)
    ticks = np.where(late & np.isin(ticks, ticks[~late]), -1, ticks)
    values, counts = np.unique(ticks[ticks >= 0], return_counts=True)
    return np.where(np.isin(ticks, values[counts > 1]), -1, ticks)
