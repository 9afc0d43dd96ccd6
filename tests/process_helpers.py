"""Helpers for tests that run the EHA nodes as OS processes from their installed commands."""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rclpy.node import Node

from eha_sim.model.params import config_dir
from eha_sim.tools.ros_run import executable

EHA = str(Path(sys.executable).with_name("eha"))
PARAMS = str(config_dir() / "eha.yaml")
# a DDS domain of its own: the in-process tests' participants stay out of this one
DOMAIN = int(os.environ["ROS_DOMAIN_ID"]) + 1


def start(name, *overrides, log=None, preexec=None, ns=None, params=True, env=None):
    """A node process from its installed command, with the params file (`params`: True for
    config/eha.yaml, or a path) and in namespace `ns` (`-r __ns:=`), `env` added to the
    environment; its output to the file `log`, else to a temporary file (never an unread
    pipe: a full pipe blocks the node). `output(p)` reads it."""
    params_file = PARAMS if params is True else str(params) if params else None
    args = [executable(name), "--ros-args"] + (["--params-file", params_file] if params_file else [])
    if ns:
        args += ["-r", f"__ns:={ns}"]
    for o in overrides:
        args += ["-p", o]
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), **(env or {})}
    out = open(log, "w+") if log else tempfile.TemporaryFile("w+")  # noqa: SIM115 - lives with the process
    p = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, text=True, env=env,
                         preexec_fn=preexec)
    p.log = out
    return p


def stop(*procs, sig=signal.SIGINT, timeout=20.0) -> list[int | None]:
    """Stop the processes with `sig` (Ctrl-C by default) and return their exit codes; one that
    has not ended within `timeout` is killed and its code is None. What a process that did
    not exit with 0 printed goes to stdout, whole."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            codes.append(None)
        if codes[-1] != 0:  # all it printed, in the test's captured output (shown on a failure)
            print(f"--- {' '.join(p.args)} exited with {codes[-1]}:\n{output(p, tail=100_000)}")
    return codes


def output(p, tail=3000) -> str:
    """The end of what process `p` printed."""
    p.log.flush()
    p.log.seek(0)
    return p.log.read()[-tail:]


def wait_for_tick(tick: int, procs=(), timeout: float = 120.0, topic: str | None = None) -> None:
    """Wait until the plant on DOMAIN has published the state of `tick` (a subscriber of the
    test's own, on `topic`: the joint states by default), the processes `procs` still running."""
    from ros_helpers import ros_context, spin_for

    from eha_msgs_py import contract
    from eha_msgs_py.cdr import stamp_ns

    latest = [-1]
    with ros_context(DOMAIN) as (ctx, ex):
        node = Node("tick_watch", context=ctx)
        node.create_subscription(contract.TYPES[contract.JOINT_STATES], topic or contract.JOINT_STATES,
                                 lambda data: latest.__setitem__(0, max(latest[0], stamp_ns(data))),
                                 contract.QOS, raw=True)
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        while latest[0] < tick * 1_000_000:
            assert all(p.poll() is None for p in procs), [output(p) for p in procs]
            assert time.monotonic() < deadline, f"tick {tick} not reached: {latest[0]} ns"
            spin_for(ex, 0.1)


def recorder_status(ready, timeout: float = 60.0) -> dict:
    """The bag recorder's /diagnostics values on DOMAIN once `ready(values)` holds."""
    from ros_helpers import ros_context, spin_for

    from eha_sim.tools.probe import DiagnosticsProbe

    with ros_context(DOMAIN) as (ctx, ex):
        probe = DiagnosticsProbe(context=ctx)
        ex.add_node(probe)
        done = spin_for(ex, timeout, lambda: ready(probe.status.get("eha_bag_recorder: status", {})))
        assert done, f"timed out; the recorder's last status: {probe.status.get('eha_bag_recorder: status')}"
        return probe.status["eha_bag_recorder: status"]
