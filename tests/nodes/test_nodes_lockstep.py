"""The three nodes in one process, in lockstep over topics, against the headless loop."""

import numpy as np
import pytest
from ros_helpers import overrides, ros_context, spin_for, spin_until

from eha_controller.controller_node import ControllerNode
from eha_sim.experiments.scenarios import load_scenarios, run_scenario
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.tools.probe import StateProbe

DURATION = 3.0  # s: the step, settling, the load step at 2.5 s and the recovery


def lockstep_run(duration=DURATION):
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="step", setpoint__value=0.01))
        load = LoadNode(context=ctx, parameter_overrides=overrides(use_sim_time=True))
        for n in (probe, ctrl, load):
            ex.add_node(n)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(stop_time=duration))
        ex.add_node(plant)
        spin_until(ex, lambda: plant.stopped, timeout=120)
        last_ns = round(duration * 1e9)
        spin_until(ex, lambda: probe.complete(last_ns), 10)
        return probe.trajectory(), plant


@pytest.fixture(scope="module")
def headless():
    s = load_scenarios()["step_load"]
    s = s.__class__(**{**s.__dict__, "duration": DURATION})
    return run_scenario(s)["nonlinear"]


def test_lockstep_over_topics_equals_headless_loop(headless):
    tr, plant = lockstep_run()
    n = round(DURATION * 1000) + 1
    assert len(tr["t"]) == n
    assert np.array_equal(tr["t"], headless["t"])
    # identical to the last bit: the shells lose nothing
    assert np.array_equal(tr["position"], headless["position"])
    assert np.array_equal(tr["p1"], headless["p1"])
    assert np.array_equal(tr["voltage"][:-1], headless["voltage"][:-1])
    assert plant.actuators[0].counts["rejected"] == 0
    # the scenario happened: step reached, load sag at 2.5 s
    assert abs(tr["position"][2400] - 0.01) < 2e-4
    assert tr["position"][2500:].min() < 0.0095


def test_ramp_over_topics_equals_headless_loop():
    """A scripted ramp setpoint (evaluated on the stamps) and stick-slip: still bit for bit."""
    s = load_scenarios()["friction_compensation"]
    s = s.__class__(**{**s.__dict__, "duration": 1.5})
    headless = run_scenario(s)["gain_variable"]
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx, pressures=False, voltage=False)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="ramp", setpoint__slope=7.5e-5, kp=3000.0,
            ki=3000.0, kd=0.0, mode="gain_variable", gain_k1=9.0, gain_t=1000.0))
        for n in (probe, ctrl):
            ex.add_node(n)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            stop_time=1.5, wait_for_load=False, start_subscribers=2))
        ex.add_node(plant)
        spin_until(ex, lambda: probe.complete(round(1.5e9)), 120)
        tr = probe.trajectory()
    assert np.array_equal(tr["position"], headless["position"])
    assert np.abs(headless["velocity"]).max() > 1e-3  # slips happened


def test_two_lockstep_runs_are_identical():
    a, _ = lockstep_run(0.6)
    b, _ = lockstep_run(0.6)
    assert np.array_equal(a["position"], b["position"])
    assert np.array_equal(a["voltage"], b["voltage"])


def test_lockstep_with_real_sensors_equals_headless_with_the_same_seed():
    """config/sensors_realistic.yaml (noise, quantisation, lags, a delay, offsets) on the
    plant node and velocity from the measured position in the controller: what goes over the
    topics equals the headless loop's measured signals with the same seed, bit for bit."""
    from dataclasses import asdict

    from eha_controller import PositionController
    from eha_sim.experiments.closed_loop import run_closed_loop
    from eha_sim.experiments.scenarios import controller_config
    from eha_sim.model.params import config_dir, load_params, load_sensors
    from eha_sim.model.sensors import Sensors
    from eha_sim.solvers.plant import EhaPlant

    duration = 1.0
    specs, seed = load_sensors(config_dir() / "sensors_realistic.yaml")
    s = load_scenarios()["step_load"]
    load = s.load.__class__(kind="step", start=0.5, value=1e4)
    headless = run_closed_loop(
        EhaPlant(load_params()), PositionController(controller_config(
            {"velocity_source": "position"})), s.setpoint, load, duration, 1e-3,
        Sensors(specs, 1e-3, seed))
    sensor_overrides = {f"{c}_sensor__{k}": v for c, spec in specs.items()
                        for k, v in asdict(spec).items()}
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="step", setpoint__value=0.01,
            velocity_source="position"))
        load_node = LoadNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, profile__start=0.5))
        for n in (probe, ctrl, load_node):
            ex.add_node(n)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            stop_time=duration, sensor_seed=seed, **sensor_overrides))
        ex.add_node(plant)
        spin_until(ex, lambda: plant.stopped, timeout=120)
        spin_until(ex, lambda: probe.complete(round(duration * 1e9)), 10)
        tr = probe.trajectory()
        (_, _, status), = plant.statuses().values()
    assert status["sensors"] == "position,motor_angle,motor_speed,p1,p2,p_acc,current"
    assert np.array_equal(tr["position"], headless["measured_position"])
    assert np.array_equal(tr["p1"], headless["measured_p1"])
    assert np.array_equal(tr["voltage"][:-1], headless["voltage"][:-1])
    assert not np.array_equal(tr["position"], headless["position"])  # measured, not true


def test_a_recorder_in_the_handshake_is_sent_every_state_topic():
    """A recorder's subscriptions reach the plant's side of discovery one by one (seen: a bag
    7 motor currents short of its ticks under load): from its first receipt on, the plant
    sends every optional state topic, whatever subscriptions it has matched; without a
    recorder, only those with a subscriber."""
    from eha_msgs_py import contract
    from eha_msgs_py.receipt import GONE_NS

    class Spy:  # a publisher that counts what it is given to send
        def __init__(self, pub):
            self.pub, self.sent = pub, 0

        def publish(self, msg):
            self.sent += 1
            self.pub.publish(msg)

        def __getattr__(self, name):
            return getattr(self.pub, name)

    with ros_context() as (ctx, _):
        plant = PlantNode(context=ctx)
        a = plant.actuators[0]
        spies = a.pubs[1:] = [Spy(p) for p in a.pubs[1:]]
        ticks = iter(range(0, 10**9, 10**6))

        def sent_in_a_tick():
            before = [s.sent for s in spies]
            plant.publish_state(next(ticks))
            return [s.sent - b for s, b in zip(spies, before, strict=True)]

        assert sent_in_a_tick() == [0] * 4  # pressures and current: no subscriber, not sent
        plant.mode._on_receipt(contract.receipt_message("/a_recorder", 0))
        assert sent_in_a_tick() == [1] * 4
        plant.mode._on_receipt(contract.receipt_message("/a_recorder", GONE_NS))  # it left
        plant.check_subscribers()  # (the republish timer's)
        assert sent_in_a_tick() == [0] * 4


def test_tick_0_waits_for_start_recorders_recorders():
    """start_recorders: tick 0 waits until that many recorders are in the handshake, even one
    whose receipt publisher the graph does not show yet (`eha ros` missed its probe's first
    ticks that way under load); the recorder that comes late then holds every tick."""
    with ros_context() as (ctx, ex):
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            use_sim_time=True, setpoint__kind="step", setpoint__value=0.01))
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            stop_time=0.2, wait_for_load=False, discovery_time=0.0, start_recorders=1))
        for n in (ctrl, plant):
            ex.add_node(n)
        assert not spin_for(ex, 1.5, lambda: plant.mode.started)  # no recorder: no tick 0
        probe = StateProbe(context=ctx)
        ex.add_node(probe)
        spin_until(ex, lambda: probe.complete(round(0.2e9)), 60)
        assert sorted(probe.samples) == list(range(0, round(0.2e9) + 1, 10**6))
