"""Lost inputs: a load node that dies stops lockstep time until a load node is back (and the
load profile still lands on its tick); a setpoint source that goes away leaves the piston
held at the last setpoint."""

import signal

import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import overrides, ros_context, spin_for, spin_until
from std_msgs.msg import Float64

from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.tools.probe import DiagnosticsProbe, StateProbe

LOAD = "eha_load: status"


@pytest.mark.slow("a load node killed and another started: two discoveries")
def test_a_lost_load_node_stops_lockstep_time_until_one_is_back():
    with ros_context(DOMAIN) as (ctx, ex):
        # positions only: the probe may see the controller's publisher later than the plant does
        diag = DiagnosticsProbe(context=ctx)
        probe = StateProbe(context=ctx, pressures=False, voltage=False)
        for n in (diag, probe):
            ex.add_node(n)
        ctrl = start("controller_node", "use_sim_time:=true", "setpoint.kind:=step",
                     "setpoint.value:=0.01")
        load = start("load_node", "use_sim_time:=true")
        plant = start("plant_node", "real_time_factor:=1.0", "start_subscribers:=2",
                      "stop_time:=4.0")
        procs = [ctrl, load, plant]
        try:
            reached = spin_for(ex, 60, lambda: bool(probe.samples) and max(probe.samples) >= 1e9)
            assert reached, [output(p) for p in procs]
            load.send_signal(signal.SIGKILL)  # mid-run, before its 10 kN step at 2.5 s
            assert load.wait(timeout=10) == -signal.SIGKILL
            # time stands within the lookahead: two statuses in a row (1 s apart) that say the
            # plant waits, at one simulated time (an announcement still in flight may move it)
            seen = []
            stands = spin_for(ex, 30, lambda: _stands(diag.status.get("eha_plant: status"), seen))
            assert stands, seen
            assert float(seen[-1]["sim_time_s"]) < 1.2, seen
            assert contract.EXTERNAL_FORCE in seen[-1]["message"], seen
            diag.status.pop(LOAD, None)  # the killed one's
            load = start("load_node", "use_sim_time:=true")  # a load node again
            procs[1] = load
            done = lambda: probe.complete(round(4.0e9))  # noqa: E731
            spin_for(ex, 60, lambda: done() or diag.silent(LOAD))
            if not done() and diag.silent(LOAD):
                # cut off by Fast DDS, as a node started in place of a SIGKILLed one can be
                # (docs/nodes.md): it says so, and is started once more
                stop(load)
                spin_for(ex, 0.5)  # the stopped one's last statuses
                diag.status.pop(LOAD, None)
                load = procs[1] = start("load_node", "use_sim_time:=true")
                spin_for(ex, 60, done)
            assert done(), [output(p) for p in procs]
            tr = probe.trajectory()
        finally:
            codes = stop(*procs)
    assert codes == [0, 0, 0], [output(p) for p in procs]
    t, x = tr["t"], tr["position"]
    assert len(t) == 4001  # no tick lost or doubled across the gap
    assert abs(x[(t > 1.5) & (t < 2.5)] - 0.01).max() < 2e-4  # held the step through the gap
    assert 0.01 - x[t >= 2.5].min() > 1e-3  # and the new load node's step landed (the sag)
    assert 0.01 - x[(t >= 2.4) & (t < 2.5)].min() < 2e-4  # not before 2.5 s


def _stands(status, seen: list) -> bool:
    """Whether the latest two waiting statuses (kept in `seen`) give one simulated time."""
    if status is not None and status["level"] == "ERROR" and (not seen or status is not seen[-1]):
        seen.append(status)
    return len(seen) >= 2 and seen[-1]["sim_time_s"] == seen[-2]["sim_time_s"]


def test_a_lost_setpoint_source_leaves_the_piston_at_its_last_setpoint():
    from rclpy.node import Node

    with ros_context(events=True) as (ctx, ex):
        probe = StateProbe(context=ctx, pressures=False)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            start_subscribers=2, wait_for_load=False))
        operator = Node("operator", context=ctx)
        pub = operator.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
        for n in (probe, ctrl, operator, plant):
            ex.add_node(n)
        spin_until(ex, lambda: ctrl.count_publishers(contract.POSITION_COMMAND) == 1, 10)
        pub.publish(Float64(data=0.008))
        spin_until(ex, lambda: plant.tick > 1000, 60)
        ex.remove_node(operator)
        operator.destroy_node()  # the source is gone
        gone = plant.tick
        spin_until(ex, lambda: plant.tick > gone + 3000, 60)  # 3 s more of simulated time
        tr = probe.trajectory()
        status = ctrl.status()
    t, x = tr["t"], tr["position"]
    after = t > gone * 1e-3
    assert abs(x[after] - 0.008).max() < 2e-4  # held at the last setpoint, as before
    assert abs(x[t > t[-1] - 1.0] - 0.008).max() < 1e-4  # no drift (stick-slip hunting only)
    assert status[2]["setpoint"] == "topic 0.008"  # the last one from the topic, in force


def test_the_load_node_announces_again_when_the_plant_waits():
    """A plant that waits sends its tick (and /clock) again; the load node then repeats its
    announcement, so one lost before the two nodes matched cannot stall the run."""
    from rosgraph_msgs.msg import Clock

    from eha_sim.nodes.load_node import LoadNode

    with ros_context() as (ctx, _):
        load = LoadNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        sent = []
        load._publish = lambda f, stamp: sent.append(contract.time_ns(stamp))
        load._on_clock(Clock(clock=contract.to_stamp(1.0)))
        first = list(sent)
        load._on_clock(Clock(clock=contract.to_stamp(1.0)))  # the same tick again
        assert sent[len(first):] == first and first[-1] == round(1.05e9)
        load._on_clock(Clock(clock=contract.to_stamp(1.01)))  # time goes on: only what is new
        assert sent[2 * len(first):] == [round(1.06e9)]
        assert load.counts["restarts"] == 0
