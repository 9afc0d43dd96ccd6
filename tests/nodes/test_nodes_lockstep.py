"""The three nodes in one process, in lockstep over topics, against the headless loop."""

import numpy as np
import pytest
from ros_helpers import overrides, ros_context, spin_until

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
