"""The three nodes as OS processes from their installed commands, driven by a fourth node."""

import time
from pathlib import Path

import numpy as np
from process_helpers import DOMAIN, PARAMS, output, start, stop
from ros_helpers import ros_context, spin_until

from eha_msgs_py import contract
from eha_sim.experiments import evaluate, load_scenarios, run_scenario
from eha_sim.tools.probe import StateProbe


def test_processes_follow_a_setpoint_from_another_node_and_reject_the_load(tmp_path):
    from std_msgs.msg import Float64

    procs = [start("controller_node", "use_sim_time:=true"),
             start("load_node", "use_sim_time:=true")]
    try:
        with ros_context(DOMAIN, events=True) as (ctx, ex):
            probe = StateProbe(context=ctx, pressures=False, voltage=False)
            ex.add_node(probe)
            pub = probe.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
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
    # reaches and holds 10 mm (the shaped command's step stops within the friction's stick band)
    assert np.all(np.abs(x[hold] - 0.01) < 2.5e-4)
    s = load_scenarios()["step_load"]
    ref = evaluate(s, run_scenario(s))["nonlinear"]
    sag = 0.01 - x[t >= 2.5].min()
    assert abs(sag - ref["load_deviation_m"]) < 0.1 * ref["load_deviation_m"]  # as headless
    assert abs(x[-1] - 0.01) < 2e-4                          # and recovers


def test_the_controller_command_takes_its_limits_from_the_plant_of_its_params_file(tmp_path):
    """`controller_node --ros-args --params-file F`: position_limit inside the end stops of
    F's plant (a 0.15 m stroke here), refused beyond them with the rule (exit 2)."""
    mine = tmp_path / "mine.yaml"
    mine.write_text(Path(PARAMS).read_text().replace("    stroke: 0.1 ", "    stroke: 0.15 "))
    bad = start("controller_node", "position_limit:=0.07")  # config/eha.yaml: 0.1 m
    good = start("controller_node", "position_limit:=0.07", params=mine)
    try:
        assert bad.wait(timeout=30) == 2
        assert "cannot start: position_limit=0.07: must be > 0 and < 0.05 m (inside the end " \
            "stops" in output(bad)
        deadline = time.monotonic() + 30
        while "PID: answers each state" not in output(good):
            assert good.poll() is None and time.monotonic() < deadline, output(good)
            time.sleep(0.1)
    finally:
        assert stop(good) == [0]
