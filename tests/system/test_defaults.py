"""Defaults that just work: plant_node, controller_node and load_node started with no
arguments, or with only the params file, run the loop and apply the paper's 10 kN load at
2.5 s; so does the real-time plant with the README's use_sim_time flags on the others."""

import time

import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import ros_context, spin_for

from eha_msgs_py import cdr, contract
from eha_sim.tools.probe import DiagnosticsProbe


def loaded(nodes, timeout=40.0):
    """(stamp s, hydraulic force N) of the states until the piston holds the load, and the
    last statuses."""
    states = []
    with ros_context(DOMAIN) as (ctx, ex):
        probe = DiagnosticsProbe(context=ctx)
        contract.subscription(probe, contract.JOINT_STATES, lambda d: states.append(
            (cdr.stamp_ns(d) * 1e-9, cdr.read_joint_state(d)[4][0])), raw=True)
        ex.add_node(probe)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not (states and abs(states[-1][1]) > 8e3):
            assert all(p.poll() is None for p in nodes), [output(p) for p in nodes]
            spin_for(ex, 0.2)
        spin_for(ex, 1.5)
        return states, dict(probe.status)


@pytest.mark.parametrize("params, later", [(False, 0.0), (True, 0.0), (True, 6.0)],
                         ids=["no arguments", "params file only", "the plant 6 s later"])
def test_the_three_nodes_with_their_defaults_run_the_loop_with_the_load(params, later):
    nodes = [start(n, params=params) for n in ("controller_node", "load_node")]
    time.sleep(later)  # the load node has gone to the wall clock: a lockstep plant brings it back
    nodes.append(start("plant_node", params=params))
    try:
        states, statuses = loaded(nodes)
    finally:
        codes = stop(*nodes)
    assert codes == [0, 0, 0], [output(p) for p in nodes]
    assert abs(states[-1][1]) > 8e3, states[-1]  # the hydraulic force holds the 10 kN load
    t_load = next(t for t, f in states if abs(f) > 1e3)
    assert 2.5 <= t_load < 2.6  # from tick 2500 on (simulated time)
    plant, load = statuses["eha_plant: status"], statuses["eha_load: status"]
    assert plant["level"] in ("OK", "WARN") and plant["rejected_count"] == "0", plant
    assert load["follows"] == "clock"
    text = output(nodes[2], tail=20000)
    assert "[WARN]" not in text, text  # no start-up warning on a normal start
    assert "lockstep at 1000 Hz" in text  # the one line saying what it does
    assert "model (compiled, ready in " in text  # loaded before tick 0


@pytest.mark.realtime("a real-time plant at 1 kHz of wall time")
def test_a_realtime_plant_gets_the_load_with_the_readmes_sim_time_flags():
    nodes = [start("controller_node", "use_sim_time:=true"),
             start("load_node", "use_sim_time:=true", "profile.start:=1.0"),
             start("plant_node", "clock_mode:=realtime")]
    try:
        states, statuses = loaded(nodes, timeout=20.0)
    finally:
        codes = stop(*nodes)
    assert codes == [0, 0, 0], [output(p) for p in nodes]
    assert abs(states[-1][1]) > 8e3, states[-1]
    assert statuses["eha_load: status"]["follows"] == "wall"


def test_a_plant_without_the_compiled_model_says_so():
    """numba disabled (as in a workspace without it): the plant warns at start and its status
    says compiled: false."""
    from eha_sim.nodes.plant_node import NOT_COMPILED

    plant = start("plant_node", env={"NUMBA_DISABLE_JIT": "1"})
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            ex.add_node(probe)
            assert spin_for(ex, 30, lambda: "eha_plant: status" in probe.status), output(plant)
            status = probe.status["eha_plant: status"]
    finally:
        codes = stop(plant)
    assert codes == [0]
    assert status["compiled"] == "false", status
    text = output(plant, tail=20000)
    assert "[WARN]" in text and NOT_COMPILED in text and "(NOT compiled, ready in" in text, text
