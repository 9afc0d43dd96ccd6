"""Real-time scheduling of a node's threads (SCHED_FIFO), where the system allows it: as
root, with CAP_SYS_NICE, or within an rtprio limit (/etc/security/limits.conf). A real-time
loop on a loaded machine holds its rate only so: under the default scheduler two CPU-bound
processes on 2 cores take the time a 1 kHz loop needs (docs/nodes.md, "Real-time priority")."""

from __future__ import annotations

import os

TICK_PRIORITY = 50  # the real-time plant's tick thread
NODE_PRIORITY = 45  # every other thread of a real-time node: executor, DDS's receivers
REFUSED = ("no real-time priority (SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit): "
           "beside CPU-bound processes {what} come late")  # the WARN of a node refused it
_OWN = {"process": False}  # the node runs as a process of its own (`run_node`)


def own_process() -> None:
    """Called by `run_node`: this process is the node's, its threads' scheduling too."""
    _OWN["process"] = True


def realtime_priority(tid: int, priority: int) -> bool:
    """SCHED_FIFO at `priority` for one thread (0: the calling one); False where refused."""
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


def process_priority(priority: int = NODE_PRIORITY) -> bool | None:
    """SCHED_FIFO at `priority` for every thread of this process (a thread started later
    inherits its starter's); False if any was refused. None for a node hosted in another
    process (an executor of a user's, a test's): that process's scheduling is left alone."""
    if not _OWN["process"]:
        return None
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return False
    return all([realtime_priority(tid, priority) for tid in tids])
