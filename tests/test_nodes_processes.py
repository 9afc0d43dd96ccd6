"""The three nodes as OS processes from their installed commands, driven by a fourth node."""

import os
import signal
import subprocess
import tempfile
import time

import numpy as np
from ros_helpers import ros_context, spin_until

from eha_msgs_py import contract as c
from eha_msgs_py.probe import StateProbe
from eha_sim.params import config_dir
from eha_sim.ros_run import executable
from eha_sim.scenarios import evaluate, load_scenarios, run_scenario

PARAMS = str(config_dir() / "eha.yaml")
# a DDS domain of its own: the in-process tests' participants stay out of this one
DOMAIN = int(os.environ["ROS_DOMAIN_ID"]) + 1


def start(name, *overrides, log=None, preexec=None):
    """A node process from its installed command; its output to the file `log`, else to a
    temporary file (never an unread pipe: a full pipe blocks the node). `output(p)` reads it."""
    args = [executable(name), "--ros-args", "--params-file", PARAMS]
    for o in overrides:
        args += ["-p", o]
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN)}
    out = open(log, "w+") if log else tempfile.TemporaryFile("w+")  # noqa: SIM115 - lives with the process
    p = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, text=True, env=env,
                         preexec_fn=preexec)
    p.log = out
    return p


def stop(*procs, sig=signal.SIGINT, timeout=20.0) -> list[int | None]:
    """Stop the processes with `sig` (Ctrl-C by default) and return their exit codes; one that
    has not ended within `timeout` is killed and its code is None."""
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
    return codes


def output(p, tail=3000) -> str:
    """The end of what process `p` printed."""
    p.log.flush()
    p.log.seek(0)
    return p.log.read()[-tail:]


def test_processes_follow_a_setpoint_from_another_node_and_reject_the_load(tmp_path):
    from std_msgs.msg import Float64

    procs = [start("controller_node", "use_sim_time:=true"),
             start("load_node", "use_sim_time:=true")]
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = StateProbe(context=ctx, pressures=False, voltage=False)
            ex.add_node(probe)
            pub = probe.create_publisher(Float64, c.POSITION_COMMAND, c.QOS)
            deadline = time.monotonic() + 120
            spin_until(ex, lambda: pub.get_subscription_count() > 0, 60)
            spin_until(ex, lambda: True, 0.5)  # the data path too, not only the graph
            pub.publish(Float64(data=0.01))  # the step, from this fourth node
            procs.append(start("plant_node", "stop_time:=4.0", "start_subscribers:=2"))
            while not probe.complete(round(4.0e9)) and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
                assert all(p.poll() is None for p in procs), [output(p) for p in procs]
            assert probe.complete(round(4.0e9)), "the run did not finish"
            tr = probe.trajectory()
    finally:
        codes = stop(*procs)
    assert codes == [0, 0, 0], [output(p) for p in procs]  # clean shutdowns
    t, x = tr["t"], tr["position"]
    assert len(t) == 4001  # no state lost
    hold = (t > 0.5) & (t < 2.5)
    assert np.all(np.abs(x[hold] - 0.01) < 2e-4)             # reaches and holds 10 mm
    s = load_scenarios()["step_load"]
    ref = evaluate(s, run_scenario(s))["nonlinear"]
    sag = 0.01 - x[t >= 2.5].min()
    assert abs(sag - ref["load_deviation_m"]) < 0.1 * ref["load_deviation_m"]  # as headless
    assert abs(x[-1] - 0.01) < 2e-4                          # and recovers
