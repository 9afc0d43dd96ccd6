"""Two actuators on one graph, started from the installed commands under two namespaces
(`--ros-args -r __ns:=/left`): each follows its own setpoint and load, exactly as its own
headless run in lockstep (one plant node hosting both on one clock), and to its own setpoint in
real time (two plant nodes, beside two CPU-bound processes), with its joints prefixed and its
own /diagnostics status."""

import dataclasses
import subprocess
import sys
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


def headless_runs(duration):
    base = load_scenarios()["step_load"]
    out = {}
    for name, (x, t_x, f, t_f) in SIDES.items():
        s = dataclasses.replace(base, duration=duration,
                                setpoint=dataclasses.replace(base.setpoint, value=x, start=t_x),
                                load=dataclasses.replace(base.load, value=f, start=t_f))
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


BUSY_S = 10.0  # s of wall time per actuator beside the CPU-bound processes, once it moved
BAND = 2e-4  # m around the setpoint, from SETTLE_S after the piston first moved
SETTLE_S = 1.0


@pytest.mark.slow("10 s of real time on each of two plants beside two CPU-bound processes")
@pytest.mark.realtime("two real-time plants at 1 kHz and two CPU-bound processes of the test's")
def test_two_realtime_actuators_beside_two_cpu_bound_processes_hold_their_setpoints():
    """Overload: two real-time actuators (a plant and a controller each, under two namespaces)
    and two CPU-bound processes on the machine's cores. On real-time priority the loops keep
    their rate beside them: each piston settles on its setpoint and stays within BAND of it,
    nowhere near an end stop; each plant and controller says it ran on that priority."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    nodes = []
    try:
        for name in SIDES:
            ctrl, _ = side_args(name)
            nodes += [start("plant_node", "clock_mode:=realtime", f"joint_prefix:={name}_",
                            ns=f"/{name}"),
                      start("controller_node", f"joint_prefix:={name}_", *ctrl, ns=f"/{name}")]
        x = {name: [] for name in SIDES}  # (stamp ns, position m) as the probe gets them
        with ros_context(DOMAIN) as (ctx, ex):
            probe = DiagnosticsProbe(context=ctx)
            for name in SIDES:
                joints = contract.joint_names(f"{name}_")
                probe.create_subscription(
                    contract.TYPES[contract.JOINT_STATES], f"/{name}/eha/joint_states",
                    lambda d, n=name, j=joints: x[n].append(contract.piston_measurement(d, j)[:2]),
                    contract.QOS, raw=True)
            ex.add_node(probe)
            deadline = time.monotonic() + 60  # start-up, discovery, the controllers' first answers
            while time.monotonic() < deadline and not all(_moved(v) is not None for v in x.values()):
                spin_for(ex, 0.2)
            spin_for(ex, BUSY_S + 1.5)  # + a status of each
            statuses = dict(probe.status)
    finally:
        codes = stop(*nodes)
        for p in busy:
            p.kill()
            p.wait()
    assert codes == [0] * len(nodes), [output(p) for p in nodes]
    for name, (setpoint, *_) in SIDES.items():
        moved_ns = _moved(x[name])
        assert moved_ns is not None, name
        after = np.array([p for t, p in x[name] if t >= moved_ns + SETTLE_S * 1e9])
        # the probe, of the default scheduler, beside four CPU-bound processes (two of the
        # suite's run) had 6134 states of one actuator in up to 60 s: it samples the loop;
        # the plant's status counts the ticks
        assert len(after) > 100, (name, len(after))
        assert np.abs(after).max() < 0.045, name  # never near the end stops at 50 mm
        off = np.abs(after - setpoint).max()
        assert off < BAND, (name, off)
        plant, controller = (statuses[f"{name}/eha_{n}: status"] for n in ("plant", "controller"))
        assert plant["realtime_priority"] == controller["realtime_priority"] == "true", name
        assert plant["joints"] == f"{name}_piston,{name}_motor" and plant["clock_mode"] == "realtime"
        assert int(plant["ticks"]) > BUSY_S * 1000, (name, plant)
        assert abs(float(plant["period_mean_ms"]) - 1.0) < 0.02, (name, plant)
        assert int(plant["overruns_count"]) < 0.01 * int(plant["ticks"]), (name, plant)


def _moved(states) -> int | None:
    """The stamp (ns) of the first state whose piston has left 0 (the controller answered)."""
    return next((t for t, p in states if abs(p) > 1e-5), None)
