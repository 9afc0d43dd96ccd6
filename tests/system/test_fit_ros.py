"""`eha fit` on a ground truth recorded over ROS: a plant node whose parameters were changed
from config/eha.yaml, driven by a setpoint node of our own (steps on a sine) and a load step,
recorded by the bag recorder, measurement noise added to the recorded signals; the fit from
the default file recovers each changed parameter within 3 % and its interval."""

import json
import re
import subprocess
import time

import pytest
from bag_helpers import noisy_copy
from fit_helpers import holds
from process_helpers import DOMAIN, EHA, output, recorder_status, start, stop
from ros_helpers import ros_context, spin_for, spin_until

from eha_msgs_py import contract
from eha_sim.experiments.fit import excitation
from eha_sim.model.params import load_params, write_ros_file
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.tools.bench import FIT_CHANGES, FIT_NOISE

DURATION = 3.0
REALTIME_FREE = ("viscous_friction", "pump_internal_leakage")


def fit_noisy(bag, tmp_path, free) -> tuple[subprocess.CompletedProcess, object]:
    """`eha fit` of the bag with the measurement noise added: its output and the fitted file."""
    noisy = noisy_copy(bag, tmp_path / "noisy", FIT_NOISE, seed=4)
    fitted_file = tmp_path / "fitted.yaml"
    r = subprocess.run([EHA, "fit", str(noisy), "--free", ",".join(free), "--out",
                        str(fitted_file)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return r, fitted_file


def assert_recovered(truth: dict, fitted_file, out: str) -> None:
    """Each changed parameter within 3 % and inside its estimate's 99.9 % interval (each run
    is a new draw: when the setpoints reach the controller varies; `fit_helpers.holds`)."""
    fitted = load_params(fitted_file)
    for key, true in truth.items():
        assert abs(getattr(fitted, key) / true - 1) < 0.03, (key, out)
        low, high = map(float, re.search(rf"{key} .*\[(\S+), (\S+)\]", out).groups())
        assert holds(low, high, true), (key, out)
    assert "not identifiable" not in out


@pytest.mark.slow("a run recorded over ROS, then the fit's least squares on it")
def test_a_fit_of_a_recorded_plant_recovers_its_changed_parameters(tmp_path):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    default = load_params()
    truth = {k: getattr(default, k) * f for k, f in FIT_CHANGES.items()}
    truth_file = tmp_path / "truth.yaml"
    write_ros_file(None, truth_file, "eha_plant", truth, "the recorded actuator")
    bag = tmp_path / "bag"
    procs = [start("bag_recorder", f"output:={bag}", "use_sim_time:=true"),
             start("controller_node", "use_sim_time:=true"),
             start("load_node", "use_sim_time:=true", "profile.kind:=step",
                   "profile.value:=10000.0", f"profile.start:={DURATION / 2}")]
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            node = Node("setpoint_source", context=ctx)  # the excitation, on the plant's clock
            pub = node.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
            node.create_subscription(Clock, "/clock", lambda c: pub.publish(Float64(
                data=excitation(c.clock.sec + c.clock.nanosec * 1e-9))), 10)
            ex.add_node(node)
            spin_until(ex, lambda: pub.get_subscription_count() > 0, 60)
            pub.publish(Float64(data=excitation(0.0)))
            plant = start("plant_node", f"stop_time:={DURATION}", "start_subscribers:=2",
                          "discovery_time:=0.0", params=truth_file)
            procs.append(plant)
            deadline = time.monotonic() + 120
            while "stop_time" not in output(plant) and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
                assert all(p.poll() is None for p in procs), [output(p) for p in procs]
            assert "stop_time" in output(plant), output(plant)
            spin_for(ex, 1.0)  # the last states to the recorder
    finally:
        codes = stop(*procs)
    assert codes == [0] * len(procs), [output(p) for p in procs]
    r, fitted_file = fit_noisy(bag, tmp_path, FIT_CHANGES)
    fitted = load_params(fitted_file)
    assert_recovered(truth, fitted_file, r.stdout)
    # the fitted file replays the recorded inputs within the noise (position RMS, segments)
    after = float(re.search(r"position \S+ -> (\S+),", r.stdout).group(1))
    assert after < 1.5 * FIT_NOISE["position"], r.stdout
    with ros_context() as (ctx, _):  # the plant node loads the written file as it is
        node = PlantNode(context=ctx, cli_args=["--ros-args", "--params-file", str(fitted_file)])
        got = {k: node.get_parameter(k).value for k in truth}
        node.destroy_node()
    assert got == {k: getattr(fitted, k) for k in truth}



@pytest.mark.realtime("a real-time plant recorded on the wall clock")
@pytest.mark.slow("a real-time run recorded, then the fit's least squares on it")
def test_a_fit_of_a_real_time_recording_recovers_its_changed_parameters(tmp_path, realtime_over):
    """The plant in real time, the controller on its own sine, the load node's 10 kN step and
    the recorder, all on the wall clock: the controller's answer comes too late for some ticks
    (the plant steps on the command before), and the bag's /eha/applied_input says what each
    tick applied; the fit on it recovers the changed parameters as on a lockstep recording."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node

    from eha_sim.bags.io import read_messages

    default = load_params()
    truth = {k: getattr(default, k) * FIT_CHANGES[k] for k in REALTIME_FREE}
    truth_file = tmp_path / "truth.yaml"
    write_ros_file(None, truth_file, "eha_plant", truth, "the recorded actuator")
    bag = tmp_path / "bag"
    procs = [start("bag_recorder", f"output:={bag}"),
             start("controller_node", "setpoint.kind:=sine", "setpoint.amplitude:=0.003",
                   "setpoint.frequency:=1.0"),
             start("load_node", "profile.kind:=step", "profile.value:=10000.0",
                   "profile.start:=2.0")]
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            # the load node's profile runs on its wall clock once it publishes: the plant
            # starts then, so the step falls in the run
            forces = []
            node = Node("force_watch", context=ctx)
            node.create_subscription(WrenchStamped, contract.EXTERNAL_FORCE, forces.append, 10)
            ex.add_node(node)
            spin_until(ex, lambda: bool(forces), 60)
            plant = start("plant_node", "clock_mode:=realtime", "stop_time:=3.0",
                          "start_subscribers:=2", params=truth_file)  # the recorder, the controller
            procs.append(plant)
            deadline = time.monotonic() + 120
            while "stop_time" not in output(plant) and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            assert "stop_time" in output(plant), [output(p) for p in procs]
        ticks = int(re.search(r"reached after (\d+) ticks", output(plant))[1])
        # every state and applied input written, lost (counted) or sent before the recorder joined
        status = recorder_status(lambda s: all(
            sum(json.loads(s.get(k, "{}")).get(topic, 0) for k in ("written", "lost", "joined_after"))
            >= n for topic, n in ((contract.JOINT_STATES, ticks), (contract.APPLIED_INPUT, ticks - 1))))
    finally:
        codes = stop(*procs)
        realtime_over()  # the fit is not timed
    assert codes == [0] * len(procs), [output(p) for p in procs]
    assert json.loads(status.get("joined_after", "{}")).get(contract.JOINT_STATES, 0) == 0, status
    sent = {}
    for topic, _, msg in read_messages(bag, [contract.VOLTAGE_COMMAND, contract.APPLIED_INPUT]):
        sent.setdefault(topic, {})[contract.time_ns(msg.header.stamp)] = msg.effort[-1]
    both = set(sent[contract.VOLTAGE_COMMAND]) & set(sent[contract.APPLIED_INPUT])
    late = sum(sent[contract.VOLTAGE_COMMAND][t] != sent[contract.APPLIED_INPUT][t] for t in both)
    assert late > 0.01 * len(both), (late, len(both))  # what the test is about
    r, fitted_file = fit_noisy(bag, tmp_path, REALTIME_FREE)
    after = float(re.search(r"position \S+ -> (\S+),", r.stdout).group(1))
    # what real time promises depends on whether the plant kept its ticks, which it says: a
    # python plant at 1 kHz beside the recorder, the controller and a busy core overran
    # 1-3 % of its ticks (longest period 20-330 ms) in 8 runs of 11, and then the fit
    # recovers as on a lockstep recording; in the others it overran 7-13 % (once after an
    # 8.3 s stall at tick 1), and the fit either recovered (the position residual up to 1.5
    # noise scales) or said the parameters are not identifiable or not separable: never a
    # confident wrong value. And on whether the recorder kept up: on a slower day
    # (2026-12-24) the plant kept its ticks but 11-23 % of them had no state or no applied
    # input in the bag (the recorder behind, its loss counted), the segments were cut around
    # the holes, and the position residual came to 1.7-3.4 noise scales.
    overruns, longest = plant_ticks(bag)
    whole = min(len(sent[contract.APPLIED_INPUT]), sum(
        1 for _ in read_messages(bag, [contract.JOINT_STATES]))) >= 0.95 * ticks
    if overruns <= 0.05 * ticks and longest < 0.5 and whole:
        assert_recovered(truth, fitted_file, r.stdout)
        assert after < 1.5 * FIT_NOISE["position"], r.stdout
        return
    fitted = load_params(fitted_file)
    for key, true in truth.items():
        low, high = map(float, re.search(rf"{key} .*\[(\S+), (\S+)\]", r.stdout).groups())
        said = re.search(rf"{key}: not (identifiable|separable)", r.stdout) is not None
        assert said or abs(getattr(fitted, key) / true - 1) < 0.03 and holds(low, high, true), \
            f"{key}: {overruns} overruns, longest period {longest:.3f} s, whole {whole}\n{r.stdout}"


def plant_ticks(bag) -> tuple[int, float]:
    """The plant's overrun ticks and its longest tick period (s), by its last status in the bag."""
    from eha_sim.bags.io import read_messages

    values = {}
    for _, _, msg in read_messages(bag, [contract.DIAGNOSTICS]):
        for st in msg.status:
            if st.name == "eha_plant: status":
                values = {kv.key: kv.value for kv in st.values}
    return int(values["overruns_count"]), float(values["period_max_ms"]) * 1e-3
