"""Faults set on a running plant process from another process, as `ros2 param set /eha_plant
faults "[...]"` does (its SetParameters service over DDS): a sensor dropout and its healing act
from the tick the ground truth names, nothing else is disturbed, a bad request is refused with
its reason and changes nothing. And `eha ros` on a scenario with dropouts, one to the end."""

import os
import subprocess

import numpy as np
import pytest
import yaml
from process_helpers import DOMAIN, EHA, output, start, stop
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import ros_context, spin_until

from eha_msgs_py import contract
from eha_msgs_py.cdr import stamp_ns
from eha_sim.bags.reference import trajectories
from eha_sim.model.params import config_dir

MS = 1_000_000


def test_a_dropout_set_and_healed_from_another_process_acts_from_the_ticks_its_truth_names():
    nodes = [start("controller_node", "use_sim_time:=true", "setpoint.kind:=step",
                   "setpoint.value:=0.005"),
             start("plant_node", "wait_for_load:=false", "stop_time:=8.0", "real_time_factor:=1.0")]
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            user = Node("user", context=ctx)
            ex.add_node(user)
            stamps = {contract.JOINT_STATES: [], contract.CHAMBER1_PRESSURE: []}
            for topic, got in stamps.items():
                contract.subscription(user, topic, lambda d, g=got: g.append(stamp_ns(d)),
                                      contract.QOS_KEEP, raw=True)
            truths = []
            contract.subscription(user, contract.INJECTED_FAULTS, truths.append, contract.QOS_LATCHED)
            client = user.create_client(SetParameters, "/eha_plant/set_parameters")

            def set_faults(texts):
                spin_until(ex, client.service_is_ready, 30)
                future = client.call_async(SetParameters.Request(parameters=[
                    Parameter("faults", Parameter.Type.STRING_ARRAY, texts).to_parameter_msg()]))
                spin_until(ex, future.done, 10)
                return future.result().results[0]

            def state_after(t_ns):
                """Until a state stamped after t_ns has arrived: the plant is past it (on a loaded
                machine the states reach this node late, never early)."""
                spin_until(ex, lambda: stamps[contract.JOINT_STATES] and
                           stamps[contract.JOINT_STATES][-1] > t_ns, 60)

            def dropout_start() -> int:
                spin_until(ex, lambda: len(truths) >= 2, 10)
                return round(float({kv.key: kv.value for kv in truths[1].status[0].values}["start"]) * 1e9)

            state_after(1000 * MS)
            assert set_faults(["p1_dropout size=1"]).successful
            state_after(dropout_start() + 500 * MS)  # from the tick it acts from, however late seen
            refused = set_faults(["p1_dropout size=1", "pump_internal_leakage size=-1"])
            assert not refused.successful and "must be >= 0" in refused.reason, refused.reason
            state_after(dropout_start() + 1000 * MS)
            assert set_faults([""]).successful  # `ros2 param set ... faults "['']"`: healed
            spin_until(ex, lambda: len(truths) >= 3, 10)
            state_after(contract.time_ns(truths[2].header.stamp) + 500 * MS)
    finally:
        codes = stop(*nodes)
    assert codes == [0, 0], [output(n, 6000) for n in nodes]
    # the truth: healthy at the start, the dropout from the tick after the request, healed
    assert [[s.name for s in m.status] for m in truths] == [[], ["p1_dropout"], []]
    t_on = round(float({kv.key: kv.value for kv in truths[1].status[0].values}["start"]) * 1e9)
    t_off = contract.time_ns(truths[2].header.stamp)
    assert t_off - t_on > 900 * MS  # the refused request did not heal or restart it
    # P1 is not sent from t_on up to t_off, and at every other tick; the states never stop
    js, p1 = stamps[contract.JOINT_STATES], stamps[contract.CHAMBER1_PRESSURE]
    assert js == list(range(js[0], js[-1] + 1, MS))
    last = min(js[-1], p1[-1])  # the run was left with states and pressures in flight
    assert [t for t in range(js[0], last + 1, MS) if t not in set(p1)] == list(
        range(t_on, t_off, MS))


@pytest.mark.slow("eha ros on a scenario: node processes, discovery, the whole run")
def test_eha_ros_on_a_scenario_with_dropouts_counts_them_as_not_sent(tmp_path):
    """The refeeding scenario with an accumulator-pressure dropout to the end, a P2 and a
    position dropout: the run ends, nothing is missing, the claims hold, and the recorded bag
    reads back with NaN exactly where the truth says nothing was sent."""
    scenario = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())["refeeding"]
    scenario["runs"]["with_refeeding"] = {"plant": {"faults": [
        "p_acc_dropout size=1 start=3.0", "p2_dropout size=1 start=1.0 end=1.2",
        "position_dropout size=1 start=0.5 end=0.51"]}}
    path = tmp_path / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"dropped": scenario}))
    run = subprocess.run([EHA, "ros", "dropped", "--scenarios", str(path), "--record",
                          str(tmp_path / "rec")], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN)})
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.count("missing: none") == 2 and run.stdout.count(": holds") == 3, run.stdout
    assert "chamber2_pressure 3301, accumulator_pressure 3000" in run.stdout, run.stdout
    tr = trajectories(tmp_path / "rec" / "dropped__with_refeeding")[""]
    k = np.round(tr["t"] / 1e-3).astype(int)
    assert list(k) == list(range(3501))
    for col, ticks in (("position", range(500, 510)), ("voltage", range(500, 510)),
                       ("p2", range(1000, 1200)), ("p_acc", range(3000, 3501))):
        assert list(k[np.isnan(tr[col])]) == list(ticks), col
