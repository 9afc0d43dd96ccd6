"""Inputs that stay silent while a publisher is there: a node's own check that it hears what
its graph says it should (a node started in place of a SIGKILLed one can be matched and get
nothing from Fast DDS's shared memory; a publisher of incompatible QoS is in the graph and
never matched: docs/nodes.md). The nodes say it on /diagnostics."""

from __future__ import annotations

import time
from collections.abc import Callable

SILENT_S = 5.0  # wall-clock s without a message from a publisher there before it is said


class SilentInputs:
    """Subscriptions watched for silence: when each last got a message, and since when a
    publisher has been there (matched to it or in the node's graph on its topic; checked at
    each `silent()`, about 1 Hz)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 after_s: float = SILENT_S) -> None:
        self._clock, self.after_s = clock, after_s
        self._watched: dict[str, list] = {}  # topic -> [publisher count, last message s, since s]

    def subscribe(self, node, create, topic: str, callback, **kwargs):
        """`create(node, topic, callback', **kwargs)` (e.g. contract.subscription), with the
        arrivals of callback' noted; returns the subscription."""
        entry = [None, None, None]

        def heard(msg) -> None:
            entry[1] = self._clock()
            callback(msg)

        sub = create(node, topic, heard, **kwargs)
        entry[0] = lambda: max(sub.get_publisher_count(), node.count_publishers(sub.topic_name))
        self._watched[sub.topic_name] = entry
        return sub

    def silent(self) -> list[str]:
        """The watched topics with a publisher and no message for after_s, each as
        `topic: nothing for N s from M publisher(s)`."""
        now, out = self._clock(), []
        for topic, entry in self._watched.items():
            count, last, since = entry
            publishers = count()
            if not publishers:
                entry[2] = None
                continue
            if since is None:
                entry[2] = since = now
            quiet = now - max(since, last if last is not None else since)
            if quiet >= self.after_s:
                out.append(f"{topic}: nothing for {quiet:.0f} s from {publishers} publisher(s)")
        return out
