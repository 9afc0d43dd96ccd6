"""Start only once subscribers are really there."""

from __future__ import annotations

import time


class StartGate:
    """Opens once a condition (enough subscribers) has held for `hold_s` of wall time without a
    break: the ROS graph knows a subscriber a little before its data path is matched, so a
    message sent the moment it appears can still be lost."""

    def __init__(self, hold_s: float) -> None:
        self.hold_s = hold_s
        self._since: float | None = None

    def open(self, enough: bool) -> bool:
        now = time.monotonic()
        if not enough:
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.hold_s
