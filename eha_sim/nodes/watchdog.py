"""The real-time plant's command watchdog, without ROS: no voltage command for command_timeout
(a few ticks, as a drive's command timeout) -> the safe state (0 V: the shorted winding brakes
the motor) until commands return. Before the first command the plant is in the safe state too,
which is no trip. Every trip is counted and reported: ERROR while it lasts, then WARN for
SHOWN_S with its length and time (a trip of a fraction of a second would not otherwise show on
a 1 Hz status); logged when it begins, repeats within LOG_EVERY_S counted into the next line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SHOWN_S = 10.0  # a trip is reported (WARN) this long after it ends
LOG_EVERY_S = 10.0  # trips beginning within this of the last one logged are counted, not logged
RELEASE_LOG_S = 0.5  # commands back after a safe state this long is logged
SAFE = "safe state (0 V, motor braked)"


@dataclass
class Trip:
    began: float  # monotonic s
    sim_time: float  # s, the plant's time when it began
    ended: float | None = None  # monotonic s


class Watchdog:
    """`command` on each voltage command (it only notes the time), `check` on each tick (every
    change of state, on the tick thread), `report` for the status. The times are monotonic
    seconds; timeout 0 disables it (lockstep: time waits instead)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.active = timeout > 0  # the safe state: 0 V applied (until the first command, too)
        self.trips = 0
        self.last: Trip | None = None  # the latest trip
        self._last_command = -math.inf
        self._logged_at = -math.inf  # when a trip was last logged
        self._unlogged = 0  # trips since then not logged

    @property
    def commanded(self) -> bool:
        """Whether a command has come."""
        return self._last_command > -math.inf

    def command(self, now: float) -> None:
        self._last_command = now

    def check(self, now: float, sim_time: float) -> tuple[str, str] | None:
        """The safe state on this tick: released when commands came within the timeout,
        tripped when none did. ('error', line) for a trip that begins (None for a repeat
        counted), ('info', line) for commands back after an outage, else None."""
        if not self.timeout:
            return None
        quiet = now - self._last_command > self.timeout
        if self.active and not quiet:
            self.active, last = False, self.last
            if last is None or last.ended is not None:  # the first command
                return None
            last.ended = now
            length = now - last.began
            return ("info", f"commands back after {length:.3f} s: watchdog released") \
                if length > RELEASE_LOG_S else None
        if self.active or not quiet or not self.commanded:
            return None
        self.last = Trip(now, sim_time)
        self.active, self.trips = True, self.trips + 1
        if now - self._logged_at <= LOG_EVERY_S:
            self._unlogged += 1
            return None
        more = f", {self._unlogged} more not logged since the last line" if self._unlogged else ""
        self._logged_at, self._unlogged = now, 0
        return "error", (f"no voltage command for {self.timeout:g} s at t={sim_time:.3f} s: "
                         f"{SAFE} until commands return ({self.trips} trip(s) so far{more})")

    def report(self, now: float) -> tuple[str | None, str, dict[str, str]]:
        """('error' and the status message while in the safe state after commands, 'warn'
        and a reason before the first command and for SHOWN_S after a trip, or None and '';
        the values), for the plant's /diagnostics."""
        last = self.last
        values = {"watchdog": "active" if self.active else "ok",
                  "watchdog_trips_count": str(self.trips),
                  "watchdog_last_trip_s": "none" if last is None else
                  f"{(last.ended if last.ended is not None else now) - last.began:.3f}",
                  "watchdog_last_trip_at_s": "none" if last is None else f"{last.sim_time:.3f}"}
        if self.active and not self.commanded:
            return "warn", f"no voltage command yet: {SAFE}", values
        if self.active:
            return "error", f"watchdog: no voltage command; {SAFE}", values
        if last is not None and last.ended is not None and now - last.ended < SHOWN_S:
            return "warn", (f"watchdog tripped {self.trips} time(s), the last for "
                            f"{last.ended - last.began:.3f} s at t={last.sim_time:.3f} s"), values
        return None, "", values
