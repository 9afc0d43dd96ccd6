"""Shared fixtures. DDS traffic stays on this host, on domains of the tests' own: each pytest-xdist
worker N takes ROS_DOMAIN_ID + 2 N for its in-process nodes and the next one for the node
processes it starts (process_helpers.DOMAIN), so two workers' graphs never meet."""

import fcntl
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:])
os.environ["ROS_DOMAIN_ID"] = str(int(os.environ.get("ROS_DOMAIN_ID", "57")) + 2 * _WORKER)
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import pytest  # noqa: E402

from eha_sim import load_params  # noqa: E402


@pytest.fixture(scope="session")
def params():
    """The default parameter set of config/eha.yaml."""
    return load_params()


# Without rclpy the rooms that need it are not even collected (`pytest -m "not ros"` then runs).
collect_ignore_glob = [] if importlib.util.find_spec("rclpy") else ["nodes/*", "system/*"]


def pytest_collection_modifyitems(config, items):
    """Markers by room: tests/nodes and tests/system need rclpy (`ros`); tests/system starts
    processes (`system`). `pytest -m "not ros"` runs the pure tests alone. The order is for
    pytest-xdist (`_ordered`)."""
    for item in items:
        room = item.path.parent.name
        if room in ("nodes", "system"):
            item.add_marker(pytest.mark.ros)
        if room == "system":
            item.add_marker(pytest.mark.system)
    items[:] = _ordered(items, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0")))


def _ordered(items, workers):
    """Within each kind the tests marked `slow` first, so that the workers end together. Under
    pytest-xdist's worksteal, which gives each worker a run of the list at the start, the first
    worker starts with the `realtime` tests and the second with the pure ones (tests/unit,
    which take no room lock: `pytest_runtest_protocol`), so that they run side by side; the
    others start on node tests."""
    def slow_first(group):
        return sorted(group, key=lambda item: item.get_closest_marker("slow") is None)  # stable

    realtime = slow_first(i for i in items if i.get_closest_marker("realtime"))
    pure = slow_first(i for i in items if not i.get_closest_marker("ros"))
    ros = slow_first(i for i in items if i.get_closest_marker("ros")
                     and not i.get_closest_marker("realtime"))
    if not workers:
        return realtime + ros + pure
    first = max(0, len(items) // workers - len(realtime))
    return realtime + ros[:first] + pure + ros[first:]


_ROOM = pytest.StashKey()  # the room lock file a node test holds
_CORES = len(os.sched_getaffinity(0))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config):
    """`-n auto`: a worker more than the cores (PYTEST_XDIST_AUTO_NUM_WORKERS overrides it):
    the node tests spend much of their time waiting on DDS discovery and real time, which
    another worker fills (docs/performance.md)."""
    return None if "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ else _CORES + 1


@pytest.fixture
def realtime_over(request):
    """Call it when a `realtime` test's wall-clock part is over (its nodes stopped): what it
    does after (a fit, a report) runs beside the node tests. It keeps its seat, as a pure test
    does: a real-time test after it still has one core free of CPU-bound tests."""
    def release():
        if (room := request.node.stash.get(_ROOM, None)) is not None:
            fcntl.flock(room, fcntl.LOCK_UN)
    return release


def _seat(base: str, seats: int):
    """One of `seats` lock files, the first free (polled: a pure test waits for any)."""
    while True:
        for k in range(seats):
            f = open(f"{base}.seat{k}", "a")  # closed by the caller
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return f
            except BlockingIOError:
                f.close()
        time.sleep(0.05)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under pytest-xdist a test marked `realtime` runs with no test of tests/nodes or
    tests/system beside it (its fixtures' set-up included) and with one core free of pure
    tests: what real time can promise on a 2-core machine is what it promises beside one
    CPU-bound process (a pure test, or busy loops of the tests' own making), not beside
    another test's node processes and DDS traffic. Node tests share a room (a readers-writer
    lock on files of this run, with a turnstile so that a waiting real-time test is not
    starved); each pure test takes one of as many seats as there are cores, a real-time test
    the last seat as well. A real-time test whose wall-clock part is over gives the room back
    early (`realtime_over`)."""
    uid = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if uid is None:  # nothing beside it
        return (yield)
    base = str(Path(tempfile.gettempdir()) / f"eha-pytest-{uid}")
    seats = _CORES
    if not item.get_closest_marker("ros"):  # pure
        with _seat(base, seats):
            return (yield)
    alone = item.get_closest_marker("realtime") is not None
    with open(f"{base}.turn", "a") as turn, open(f"{base}.room", "a") as room, \
            open(f"{base}.seat{seats - 1}", "a") as seat:
        fcntl.flock(turn, fcntl.LOCK_EX)
        if not alone:
            fcntl.flock(turn, fcntl.LOCK_UN)
        fcntl.flock(room, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        if alone:
            fcntl.flock(turn, fcntl.LOCK_UN)
            fcntl.flock(seat, fcntl.LOCK_EX)
        item.stash[_ROOM] = room
        try:
            return (yield)
        finally:
            fcntl.flock(room, fcntl.LOCK_UN)
            fcntl.flock(seat, fcntl.LOCK_UN)
