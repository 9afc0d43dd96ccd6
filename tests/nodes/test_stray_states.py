"""A stray or hostile joint state cannot disturb the loop: a wrong joint name, a stamp back in
time, one far ahead and one with only the motor a little ahead, sent into a lockstep run under
load, leave it equal to the headless loop to the bit (before, each reset the controller's
integral: the piston dipped)."""

import dataclasses

import numpy as np
from ros_helpers import overrides, ros_context, spin_until
from sensor_msgs.msg import JointState

from eha_controller.controller_node import ControllerNode
from eha_msgs_py import contract
from eha_sim.experiments.scenarios import load_scenarios, run_scenario
from eha_sim.nodes.load_node import LoadNode
from eha_sim.nodes.plant_node import PlantNode
from eha_sim.tools.probe import StateProbe

DURATION = 1.6  # the step, and the load from 1.0 s on


def stray(kind: str) -> JointState:
    m = JointState(name=["piston", "motor"], position=[0.03, 0.0], velocity=[0.0, 0.0])
    if kind == "name":
        m.name = ["ram", "motor"]
    if kind == "motor":  # as a state whose piston the sensors dropped, a little ahead, off the grid
        m = JointState(name=["motor"], position=[0.0], velocity=[0.0])
    m.header.stamp = contract.to_stamp(
        {"name": 1.0, "back": 0.0005, "ahead": 99999.0, "motor": 1.2000005}[kind])
    return m


def test_stray_states_leave_the_lockstep_run_equal_to_the_headless_loop():
    with ros_context() as (ctx, ex):
        probe = StateProbe(context=ctx)
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(
            setpoint__kind="step", setpoint__value=0.01))
        load = LoadNode(context=ctx, parameter_overrides=overrides(profile__start=1.0))
        pub = probe.create_publisher(JointState, contract.JOINT_STATES, contract.QOS)
        kinds = iter(["name", "back", "ahead", "motor"] * 3)
        sent = []

        def inject():
            if probe.samples and max(probe.samples) > 0.9e9 and (k := next(kinds, None)):
                pub.publish(stray(k))
                sent.append(k)

        probe.create_timer(0.05, inject)
        for n in (probe, ctrl, load):
            ex.add_node(n)
        plant = PlantNode(context=ctx, parameter_overrides=overrides(
            stop_time=DURATION, real_time_factor=1.0))  # paced: the strays land mid-run
        ex.add_node(plant)
        spin_until(ex, lambda: plant.stopped, timeout=120)
        spin_until(ex, lambda: probe.complete(round(DURATION * 1e9)), 10)
        tr = probe.trajectory()
    assert len(sent) >= 6, sent
    assert ctrl.counts["rejected"] >= 2 and ctrl.counts["held"] >= 4, ctrl.counts
    assert ctrl.counts["dropouts"] >= 1, ctrl.counts  # taken as a dropout, and moved nothing
    base = load_scenarios()["step_load"]
    ref = run_scenario(dataclasses.replace(base, duration=DURATION, load=dataclasses.replace(
        base.load, start=1.0)))["nonlinear"]
    assert np.array_equal(tr["t"], ref["t"])
    assert np.array_equal(tr["position"], ref["position"])  # to the last bit: undisturbed
