"""Two actuators on one graph, started from the installed commands under two namespaces
(`--ros-args -r __ns:=/left`): each follows its own setpoint and load, exactly as its own
headless run in lockstep (one plant node hosting both on one clock), and to its own setpoint in
real time (two plant nodes), with its joints prefixed and its own /diagnostics status."""

import dataclasses
import time

import numpy as np
import pytest
from process_helpers import DOMAIN, output, start, stop
from ros_helpers import ros_context, spin_for, spin_until

from eha_msgs_py import contract
from eha_sim.bags.io import bag_index, read_raw
from eha_sim.experiments.scenarios import load_scenarios, run_scenario
from eha_sim.tools.probe import DiagnosticsProbe, StateProbe

DURATION = 1.5
# (namespace, setpoint step value and time, load step value and time)
SIDES = {"left": (0.01, 0.0, 1.0e4, 1.0), "right": (-0.005, 0.2, -5.0e3, 0.7)}


def side_args(name):
    x, t_x, f, t_f = SIDES[name]
    ctrl = ("setpoint.kind:=step", f"setpoint.value:={x}", f"setpoint.start:={t_x}")
    load = ("profile.kind:=step", f"profile.value:={f}", f"profile.start:={t_f}")
    return ctrl, load


def headless_runs(duration, with_load=True):
    base = load_scenarios()["step_load"]
    out = {}
    for name, (x, t_x, f, t_f) in SIDES.items():
        s = dataclasses.replace(base, duration=duration,
                                setpoint=dataclasses.replace(base.setpoint, value=x, start=t_x),
                                load=dataclasses.replace(base.load, value=f * with_load, start=t_f))
        out[name] = run_scenario(s)["nonlinear"]
    return out


@pytest.fixture(scope="module")
def headless():
    return headless_runs(DURATION)


def test_one_plant_hosts_two_actuators_in_lockstep_each_equal_to_its_headless_run(headless, tmp_path):
    nodes = []
    for name in SIDES:
        ctrl, load = side_args(name)
        # a recorder in each namespace records that actuator's topics; the plant waits for both
        nodes.append(start("bag_recorder", f"output:={tmp_path / name}", "use_sim_time:=true",
                           ns=f"/{name}"))
        nodes += [start("controller_node", "use_sim_time:=true", f"joint_prefix:={name}_", *ctrl,
                        ns=f"/{name}"),
                  start("load_node", "use_sim_time:=true", *load, ns=f"/{name}")]
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            probes = {name: StateProbe(f"probe_{name}", namespace=f"/{name}", context=ctx,
                                       joints=contract.joint_names(f"{name}_"))
                      for name in SIDES}
            diag = DiagnosticsProbe(context=ctx)
            for n in (*probes.values(), diag):
                ex.add_node(n)
            plant = start("plant_node", "actuators:=[left, right]", f"stop_time:={DURATION}")
            nodes.append(plant)
            last = round(DURATION * 1e9)
            spin_until(ex, lambda: all(p.complete(last) for p in probes.values()), 120)
            spin_for(ex, 2.5, lambda: all(f"{n}/eha_plant: status" in diag.status for n in SIDES))
            statuses = dict(diag.status)
    finally:
        codes = stop(*nodes)
    assert codes == [0] * len(nodes), [output(p) for p in nodes]
    every = [k * 1_000_000 for k in range(round(DURATION * 1000) + 1)]
    for name in SIDES:
        bag = {t: [s for _, _, s, _ in read_raw(tmp_path / name, [t])]
               for t in (f"/{name}/eha/joint_states", f"/{name}/eha/voltage_command")}
        assert all(stamps == every for stamps in bag.values()), name  # every tick, once
        assert f"/{name}/eha/recorded" not in str(bag_index(tmp_path / name)[0])
        tr, ref = probes[name].trajectory(), headless[name]
        assert len(tr["t"]) == round(DURATION * 1000) + 1, name
        assert np.array_equal(tr["t"], ref["t"])
        assert np.array_equal(tr["position"], ref["position"]), name  # to the last bit
        assert np.array_equal(tr["p1"], ref["p1"]), name
        st = statuses[f"{name}/eha_plant: status"]
        assert st["joints"] == f"{name}_piston,{name}_motor"
        assert st["state_topic"] == f"/{name}/eha/joint_states"
    # each followed its own setpoint, and its own load sagged it
    assert abs(probes["left"].trajectory()["position"][900] - 0.01) < 2e-4
    assert abs(probes["right"].trajectory()["position"][600] + 0.005) < 2e-4


def _moving_for(x: list[float]) -> int:
    """States since the piston first moved (a loaded machine can start a controller late)."""
    moved = np.flatnonzero(np.abs(np.asarray(x)) > 1e-5)
    return len(x) - moved[0] if moved.size else 0


@pytest.mark.slow("3 s of real time on each of two plants after their discovery")
@pytest.mark.realtime("a real-time plant at 1 kHz of wall time")
def test_two_realtime_plants_under_two_namespaces_each_follow_their_setpoint():
    nodes = []
    for name in SIDES:
        ctrl, _ = side_args(name)
        nodes += [start("plant_node", "clock_mode:=realtime", f"joint_prefix:={name}_",
                        ns=f"/{name}"),
                  start("controller_node", f"joint_prefix:={name}_", *ctrl, ns=f"/{name}")]
    x = {name: [] for name in SIDES}
    try:
        with ros_context(DOMAIN) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            for name in SIDES:
                joints = contract.joint_names(f"{name}_")
                probe.create_subscription(
                    contract.TYPES[contract.JOINT_STATES], f"/{name}/eha/joint_states",
                    lambda d, n=name, j=joints: x[n].append(contract.piston_measurement(d, j)[1]),
                    contract.QOS, raw=True)
            ex.add_node(probe)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not all(  # 3 s of states each since the
                    _moving_for(v) > 3000 for v in x.values()):  # controller first answered
                spin_for(ex, 0.2)
            spin_for(ex, 1.5)
            statuses = dict(probe.status)
    finally:
        codes = stop(*nodes)
    assert codes == [0] * len(nodes), [output(p) for p in nodes]
    headless = headless_runs(3.0, with_load=False)  # no load node: settled on the setpoint
    for name in SIDES:
        settled = np.mean(headless[name]["position"][-200:])
        assert abs(settled - SIDES[name][0]) < 5e-5
        # real time is not to the bit: the piston stops within the friction's stick band
        assert abs(np.mean(x[name][-200:]) - settled) < 1e-4, name
        st = statuses[f"{name}/eha_plant: status"]
        assert st["joints"] == f"{name}_piston,{name}_motor" and st["clock_mode"] == "realtime"
        assert f"{name}/eha_controller: status" in statuses
