"""Injected faults on the plant node: at start (parameters), while running (`ros2 param set`,
here its service through a parameter client), the ground truth on eha/injected_faults, and
the lockstep loop with faults equal to the headless loop with the same faults."""

from contextlib import contextmanager

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import overrides, ros_context, spin_until

from eha_controller import PositionController
from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_msgs_py.cdr import stamp_ns
from eha_msgs_py.diagnostics import WARN
from eha_msgs_py.dropouts import Silences, faults_of
from eha_sim.bags.reference import trajectories
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.faults import FaultState, parse_faults
from eha_sim.model.params import ParamIndex, load_params
from eha_sim.model.sensors import Sensors
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.nodes.realtime import RESYNC_TICKS
from eha_sim.nodes.recorder_node import RecorderNode
from eha_sim.solvers.plant import EhaPlant
from eha_sim.tools.probe import StateProbe

FAULTS = ["pump_internal_leakage size=3 start=0.2 ramp=0.2", "p1_bias size=1e5 start=0.1",
          "position_dropout size=1 start=0.5 end=0.52", "friction size=1.5 start=0.6",
          "accumulator_gas_loss size=0.2 start=0.3 ramp=0.1",
          "motor_speed_dropout size=1 start=0.51 end=0.515", "p2_dropout size=1 start=0.65 end=0.75"]
DURATION = 0.8


def truth_watcher(ctx, truths: list) -> Node:
    """A node of the user's that keeps every ground truth of eha/injected_faults."""
    node = Node("user", context=ctx)
    node.create_subscription(contract.TYPES[contract.INJECTED_FAULTS],
                             contract.relative(contract.INJECTED_FAULTS), truths.append,
                             contract.QOS_LATCHED)
    return node


@contextmanager
def running_loop(truths: list, controller: dict, plant: dict):
    """A controller on a step and a plant without a load node, 0.3 s into the run, and the
    user's node: (executor, plant node, user node)."""
    with ros_context() as (ctx, ex):
        nodes = [ControllerNode(context=ctx, parameter_overrides=overrides(
                     setpoint__kind="step", **controller)),
                 PlantNode(context=ctx, parameter_overrides=overrides(wait_for_load=False,
                                                                      **plant)),
                 truth_watcher(ctx, truths)]
        for n in nodes:
            ex.add_node(n)
        spin_until(ex, lambda: nodes[1].tick > 300, 30)
        yield ex, nodes[1], nodes[2]


def test_lockstep_with_faults_equals_headless_with_the_same_faults(tmp_path):
    plant_model = EhaPlant(load_params())
    sensors = Sensors({}, 1e-3)
    headless = run_closed_loop(
        plant_model, PositionController(controller_config({})), Profile(kind="step", value=0.01),
        Profile(kind="step", start=0.4, value=1e4), DURATION, 1e-3, sensors,
        FaultState(*plant_model.packed, sensors, parse_faults(FAULTS)))
    truths = []
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="step", setpoint__value=0.01))
        load = LoadNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, profile__start=0.4))
        watcher = truth_watcher(ctx, truths)
        rec = RecorderNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, output=str(tmp_path / "bag")))
        for n in (probe, ctrl, load, watcher, rec):
            ex.add_node(n)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            stop_time=DURATION, faults=FAULTS))
        ex.add_node(plant)
        spin_until(ex, lambda: plant.stopped, timeout=120)
        spin_until(ex, lambda: probe.complete(round(DURATION * 1e9)) and truths, 10)
        tr = probe.trajectory()
        level, message, values = plant.status(plant.actuators[0])
        dropouts = ctrl.counts["dropouts"]
        waited_out = dict(plant.recorders.dropped)
        spin_until(ex, lambda: probe.recorders_hold(round(DURATION * 1e9)), 10)
    # a dropout sends nothing: the piston left out of the joint states (the motor still in
    # them), no joint state with the motor out too, no P2 for 100 ticks (twice the recorders'
    # window: the probe's receipts do not wait for what the ground truth says is not sent)
    got = {round(ns / 1e6): v for ns, v in probe.samples.items()}
    assert all(np.isnan(got[k]["position"]) and np.isfinite(got[k]["motor_angle"])
               for k in (*range(500, 510), *range(515, 520)))
    assert all("position" not in got[k] for k in range(510, 515))
    assert all("p2" not in got[k] for k in range(650, 750))
    assert "p2" in got[649] and "p2" in got[750] and not waited_out
    # the bag (the recorder in the handshake did not wait for them either) reads back with
    # NaN where nothing was sent, and without the 5 ticks that had no joint state
    bag = trajectories(tmp_path / "bag")[""]
    kb = np.round(bag["t"] / 1e-3).astype(int)
    assert len(kb) == round(DURATION * 1000) + 1 - 5 and not set(range(510, 515)) & set(kb)
    for col in ("position", "p2", "motor_speed"):
        assert np.array_equal(bag[col], headless[f"measured_{col}"][kb], equal_nan=True), col
    assert np.isnan(bag["p2"][kb == 700]) and np.isnan(bag["voltage"][kb == 505])
    k = np.round(tr["t"] / 1e-3).astype(int)
    assert len(k) == round(DURATION * 1000) + 1 - 20  # the 20 dropped frames got no answer
    assert np.all(np.isnan(headless["measured_position"][500:520]))
    assert np.array_equal(tr["position"], headless["measured_position"][k])
    assert np.array_equal(tr["p1"], headless["measured_p1"][k])
    assert np.array_equal(tr["p_acc"], headless["measured_p_acc"][k])
    assert tr["p_acc"][-1] < 0.85e6  # the gas loss: 20 % off the 1 MPa precharge
    assert np.array_equal(tr["voltage"][:-1], headless["voltage"][k][:-1])
    assert dropouts == 15  # states without the piston; the 5 without a state are not seen
    # the ground truth names every fault with its size and times; /diagnostics says it too
    last = [m for m in truths if m.status][-1]  # (a plant of an earlier test may be latched)
    truth = {s.name: {kv.key: float(kv.value) for kv in s.values} for s in last.status}
    assert truth["pump_internal_leakage"] == {"size": 3.0, "start": 0.2, "ramp": 0.2}
    assert set(truth) == {f.split()[0] for f in FAULTS}
    assert level == WARN and "faults injected" in message, message
    assert "friction size=1.5" in values["faults"]


def set_faults(ex, node, texts):
    """`ros2 param set /eha_plant faults [...]`, through the node's parameter service."""
    client = node.create_client(SetParameters, "/eha_plant/set_parameters")
    spin_until(ex, client.service_is_ready, 10)
    future = client.call_async(SetParameters.Request(parameters=[
        Parameter("faults", value=texts).to_parameter_msg()]))
    spin_until(ex, future.done, 10)
    return future.result().results[0]


def test_a_fault_set_while_running_acts_from_the_next_tick_and_bad_ones_are_refused():
    truths = []
    with running_loop(truths, dict(use_sim_time=True, setpoint__value=0.01),
                      dict(start_subscribers=1, real_time_factor=1.0)) as (ex, plant, user):
        a = plant.actuators[0]
        healthy = a.faults.p[ParamIndex.KIP]
        result = set_faults(ex, user, ["pump_internal_leakage size=4"])
        assert result.successful, result.reason
        start = plant.faults[0][0].start
        spin_until(ex, lambda: a.plant.time >= start + 0.01, 10)
        assert a.faults.p[ParamIndex.KIP] == 4 * healthy
        spin_until(ex, lambda: truths and truths[-1].status, 10)
        stamp = truths[-1].header.stamp
        assert round(start * 1e9) == stamp.sec * 10**9 + stamp.nanosec  # the tick it acts from
        assert truths[-1].status[0].name == "pump_internal_leakage"
        # bad requests: refused with the reason, nothing changes
        for texts, words in ((["pump_leak size=2"], "unknown fault"),
                             (["friction size=-1"], "must be >= 0"),
                             (["friction size=2 start=0"], "start=0 s is past (the plant is at")):
            result = set_faults(ex, user, texts)
            assert not result.successful and words in result.reason, result.reason
        assert plant.faults[0][0].name == "pump_internal_leakage"
        res = plant.set_parameters([Parameter("rate", value=500.0)])[0]
        assert not res.successful and "read-only" in res.reason
        # healed: no fault (`ros2 param set /eha_plant faults "['']"`: the CLI cannot send [])
        assert set_faults(ex, user, [""]).successful
        spin_until(ex, lambda: a.faults.p[ParamIndex.KIP] == healthy, 10)
        assert not truths[-1].status  # the ground truth says: none


@pytest.mark.realtime("a real-time plant at 1 kHz of wall time")
def test_a_fault_set_on_a_real_time_plant_acts_on_its_tick_thread():
    """In real time the ticks run on a thread of their own: a fault set over the parameter
    service is taken at the start of a tick, a heal too, and the ground truth is stamped on
    the ROS clock the states carry."""
    truths = []
    with running_loop(truths, dict(setpoint__value=0.005),
                      dict(clock_mode="realtime")) as (ex, plant, user):
        a = plant.actuators[0]
        healthy = a.faults.p[ParamIndex.R]
        assert set_faults(ex, user, ["winding_resistance size=2"]).successful
        spin_until(ex, lambda: a.faults.p[ParamIndex.R] == 2 * healthy, 5)
        spin_until(ex, lambda: truths and truths[-1].status, 5)
        stamp = truths[-1].header.stamp.sec + truths[-1].header.stamp.nanosec * 1e-9
        assert abs(stamp - user.get_clock().now().nanoseconds * 1e-9) < 5.0  # the ROS clock
        assert set_faults(ex, user, [""]).successful
        spin_until(ex, lambda: a.faults.p[ParamIndex.R] == healthy, 5)
        assert not plant.failed
        # a dropout: the truth's times with its clock_offset are on the states' clock, so
        # what it says was not sent is what was not sent, but for what the plant's lag behind
        # the wall clock moved since the truth was sent (all 150 ticks off without the offset)
        stamps = {contract.JOINT_STATES: [], contract.CHAMBER1_PRESSURE: []}
        for topic, got in stamps.items():
            contract.subscription(user, topic, lambda d, g=got: g.append(stamp_ns(d)),
                                  contract.QOS_KEEP, raw=True)
        spin_until(ex, lambda: stamps[contract.CHAMBER1_PRESSURE], 5)  # (sent once seen)
        t = plant.tick_time(plant.tick)  # a window of 150 ticks from 0.1 s on
        assert set_faults(ex, user, [f"p1_dropout size=1 start={t + 0.1:.3f} end={t + 0.25:.3f}"
                                     ]).successful
        first = stamps[contract.CHAMBER1_PRESSURE][-1]  # then every state and P1 to 0.6 s on
        offsets = []  # the stamp of simulated time 0 as the plant's lag moves it

        def through() -> bool:
            offsets.append(plant.mode.offset_ns)
            return min(stamps[contract.JOINT_STATES][-1],
                       stamps[contract.CHAMBER1_PRESSURE][-1]) > first + 0.6e9
        spin_until(ex, through, 10)
    silences = Silences()
    for m in truths:
        silences.truth(*faults_of(m))
    js, p1 = stamps[contract.JOINT_STATES], set(stamps[contract.CHAMBER1_PRESSURE])
    js = [t for t in js if min(p1) <= t <= max(p1)]
    unsent = [t not in p1 for t in js]
    said = [silences.silent(contract.CHAMBER1_PRESSURE, t) for t in js]
    gone = [t for t, u in zip(js, unsent, strict=True) if u]  # P1 stamps not sent
    told = [t for t, x in zip(js, said, strict=True) if x]  # the truth's window on the stamps
    # the dropout is one run of states without P1: its 150 ticks when the tick thread kept up
    # (1 ms between the stamps), fewer on a loaded machine, where it skips deadlines it missed
    # by more than RESYNC_TICKS (realtime.Ticker). There P1 samples are lost besides, outside
    # the window, when this node's reader lags more than the publisher's 100 samples behind
    # (9 % of them beside two CPU-bound processes): the stream still arrives, most of it
    idx = [js.index(t) for t in gone]
    cuts = [0, *(k for k in range(1, len(idx)) if idx[k] != idx[k - 1] + 1), len(idx)]
    window = max((gone[i:j] for i, j in zip(cuts, cuts[1:], strict=False)), key=len)
    assert len(window) == 150 or np.diff(window).max() > 1_000_000, len(window)
    outside = [t for t in js if not window[0] <= t <= window[-1]]
    assert sum(t in p1 for t in outside) >= 0.8 * len(outside), (len(outside), len(gone))
    # the bound: how far the offset moved from the truth's, sampled as the test spun, and a
    # lag the tick thread has not caught up yet when sampled (under RESYNC_TICKS ticks)
    truth_offset = next(v["clock_offset"] for m in reversed(truths) for name, v in faults_of(m)[1]
                        if name == "p1_dropout") * 1e9
    bound = max(abs(o - truth_offset) for o in offsets) + (RESYNC_TICKS + 1) * 1e6
    assert told and abs(told[0] - window[0]) <= bound and abs(told[-1] - window[-1]) <= bound, bound


def test_a_plant_hosting_two_actuators_takes_faults_for_one_or_for_both():
    truths = {"left": [], "right": []}
    with ros_context() as (ctx, ex):
        user = Node("user", context=ctx)
        for name, got in truths.items():
            user.create_subscription(contract.TYPES[contract.INJECTED_FAULTS],
                                     contract.relative(contract.INJECTED_FAULTS, name),
                                     got.append, contract.QOS_LATCHED)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            actuators=["left", "right"], wait_for_load=False,
            faults=["left/pump_internal_leakage size=3", "friction size=2"]))
        ex.add_node(user)
        spin_until(ex, lambda: truths["left"] and truths["right"], 10)
        left, right = (a.faults.p for a in plant.actuators)
        healthy = load_params()
        assert left[ParamIndex.KIP] == 3 * healthy.pump_internal_leakage
        assert right[ParamIndex.KIP] == healthy.pump_internal_leakage
        assert left[ParamIndex.FC] == right[ParamIndex.FC] == 2 * healthy.coulomb_friction
        assert [s.name for s in truths["left"][-1].status] == ["pump_internal_leakage", "friction"]
        assert [s.name for s in truths["right"][-1].status] == ["friction"]
        statuses = plant.statuses()
        assert [v[2]["faults"].split(" ")[0] for v in statuses.values()] == [
            "pump_internal_leakage", "friction"]
        # another actuator's name, or one fault twice on one actuator: refused, nothing changes
        assert "no actuator 'middle'" in plant._set_faults(["middle/friction size=2"])
        assert "given twice" in plant._set_faults(["right/friction size=3", "friction size=2"])
        assert plant._set_faults(["right/friction size=3"]) == ""
        spin_until(ex, lambda: len(truths["left"]) == len(truths["right"]) == 2, 10)
        assert not truths["left"][-1].status  # healed
        assert [s.message for s in truths["right"][-1].status] == ["friction size=3 start=0.001 ramp=0"]
        plant.destroy_node()
