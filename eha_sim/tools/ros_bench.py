"""Benchmark of the ROS 2 nodes: lockstep speed in one process and across processes, and the
tick period of the real-time mode (printed by `eha bench` as name=value lines)."""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path

import yaml

from eha_sim.experiments.scenarios import load_scenarios
from eha_sim.tools.ros_run import NODES, node_env, params_for, start_nodes, stop_nodes

REALTIME_S = 10.0  # the plant's statistics cover its last 10 000 ticks
WARMUP_S = 3.0  # past DDS discovery, which costs the first second a few late ticks


def lockstep_inprocess(duration: float) -> float:
    """Real-time factor of the step-and-load loop with the three nodes in one process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from eha_controller.controller_node import ControllerNode
    from eha_msgs_py.node_main import make_executor
    from eha_sim.nodes.load_node import LoadNode
    from eha_sim.nodes.plant_node import PlantNode

    ctx = Context()
    rclpy.init(context=ctx)
    ex = make_executor(ctx)
    sim = [Parameter("use_sim_time", value=True)]
    nodes = [ControllerNode(context=ctx, parameter_overrides=sim + [
                 Parameter("setpoint.kind", value="step"), Parameter("setpoint.value", value=0.01)]),
             LoadNode(context=ctx, parameter_overrides=sim)]
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("stop_time", value=duration),
                                                        Parameter("start_subscribers", value=1)])
    nodes.append(plant)
    try:
        for n in nodes:
            ex.add_node(n)
        deadline = time.monotonic() + 600
        while not plant.stopped and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic()
        return duration / (end - plant.t_start)
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def lockstep_multiprocess(executor: str = "events", record: bool = False) -> float:
    """Real-time factor of the step-and-load scenario, three node processes spinning the
    given executor (EHA_EXECUTOR), as the plant reports it at stop_time (tick 0 to the last
    tick, start-up excluded); with `record`, a bag_recorder process records the run."""
    s = load_scenarios()["step_load"]
    with tempfile.TemporaryDirectory(prefix="eha_bench_") as tmp:
        doc = params_for(s, s.runs[0], record=Path(tmp) / "bag" if record else None)
        doc["eha_plant"]["ros__parameters"]["start_subscribers"] = 1  # the controller
        path = Path(tmp) / "params.yaml"
        path.write_text(yaml.safe_dump(doc))
        names = NODES + ("bag_recorder",) if record else NODES
        procs = start_nodes(path, {**node_env(), "EHA_EXECUTOR": executor}, Path(tmp), names)
        try:
            log = Path(tmp) / "plant_node.log"
            deadline = time.monotonic() + 600
            while time.monotonic() < deadline:
                m = re.search(r"real-time factor ([0-9.]+).*", log.read_text())
                if m:
                    if os.environ.get("EHA_BENCH_VERBOSE"):
                        print(m.group(0))
                    return float(m.group(1))
                if procs[-1].poll() is not None:  # the plant (started last)
                    raise RuntimeError(f"plant_node exited: {log.read_text()[-2000:]}")
                time.sleep(0.2)
            raise TimeoutError("the lockstep run did not finish")
        finally:
            stop_nodes(procs)


def realtime_periods() -> dict[str, float]:
    """Tick period statistics of the real-time plant over REALTIME_S with the controller,
    after WARMUP_S."""
    import rclpy
    from rclpy.context import Context

    from eha_msgs_py.node_main import make_executor
    from eha_sim.tools.probe import DiagnosticsProbe

    doc = {"eha_plant": {"ros__parameters": {"clock_mode": "realtime"}},
           "eha_controller": {"ros__parameters": {"setpoint": {"kind": "step", "value": 0.01}}},
           "eha_load": {"ros__parameters": {}}}
    with tempfile.TemporaryDirectory(prefix="eha_bench_") as tmp:
        path = Path(tmp) / "params.yaml"
        path.write_text(yaml.safe_dump(doc))
        procs = start_nodes(path, node_env(), Path(tmp), names=("controller_node", "plant_node"))
        ctx = Context()
        rclpy.init(context=ctx)
        ex = make_executor(ctx)
        probe = DiagnosticsProbe(context=ctx)
        ex.add_node(probe)
        try:
            first = None
            deadline = time.monotonic() + REALTIME_S + 60
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.1)
                st = probe.status.get("eha_plant: status")
                if st and first is None:
                    first = time.monotonic()
                if first and time.monotonic() - first > REALTIME_S + WARMUP_S:
                    break
            st = probe.status["eha_plant: status"]
            return {"realtime_period_mean_ms": round(float(st["period_mean_ms"]), 4),
                    "realtime_period_p99_ms": round(float(st["period_p99_ms"]), 4),
                    "realtime_period_max_ms": round(float(st["period_max_ms"]), 4),
                    "realtime_overruns": int(st["period_overruns"]),
                    "realtime_ticks": int(st["ticks"])}
        finally:
            stop_nodes(procs)
            ex.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)


BARE_LOOP = """
import os, sys, time
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({priority}))
except OSError:
    pass
dt, n, late, last = 1e-3, int(sys.argv[1]), 0, None
next_t = time.perf_counter()
for _ in range(n):
    next_t += dt
    delay = next_t - time.perf_counter() - {spin}
    if delay > 0:
        time.sleep(delay)
    while time.perf_counter() < next_t:
        pass
    now = time.perf_counter()
    late += last is not None and now - last > 2 * dt
    last = now
print(late)
"""


def bare_loop_overruns(seconds: float = REALTIME_S) -> int:
    """Overruns (periods over 2 ms) of a bare 1 kHz Python loop, no ROS, the plant's tick
    timing (sleep, then spin to the deadline, SCHED_FIFO where allowed), in a process of its
    own: what the machine itself allows, the floor under realtime_overruns."""
    import subprocess
    import sys

    from eha_msgs_py.priority import TICK_PRIORITY
    from eha_sim.nodes.realtime import SPIN_S

    loop = BARE_LOOP.format(priority=TICK_PRIORITY, spin=SPIN_S)
    out = subprocess.run([sys.executable, "-c", loop, str(round(seconds * 1000))],
                         capture_output=True, text=True, check=True, timeout=seconds + 30)
    return int(out.stdout)


ROUNDTRIP = """
import sys, time, rclpy
from eha_msgs_py import cdr
from eha_msgs_py import contract
from eha_msgs_py.node_main import make_executor
from eha_sim.solvers.plant import PlantState
from eha_sim.experiments.scenarios import build, load_scenarios
role, n, work = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "work"
rclpy.init()
node = rclpy.create_node("eha_bench_" + role)
ex = make_executor()
ex.add_node(node)
plant, law = build(s := load_scenarios()["step_load"], s.runs[0]) if work else (None, None)
if role == "echo":  # the controller's part: a command stamped with the state it answers
    pub = node.create_publisher(contract.TYPES[contract.VOLTAGE_COMMAND], "/eha_bench/command", contract.QOS)
    def answer(d):
        if work:  # the controller's law on the measured piston
            ns, x, v = contract.piston_measurement(d)
            u = law.update(0.01, x, v, 1e-3)
        else:
            ns, u = cdr.stamp_ns(d), 0.0
        pub.publish(contract.voltage_message(u, ns))
    node.create_subscription(contract.TYPES[contract.JOINT_STATES], "/eha_bench/state", answer,
                             contract.QOS, raw=True)
    while True:
        ex.spin_once(timeout_sec=1.0)
answers = []  # the plant's part: a state, then wait for its answer
pub = node.create_publisher(contract.TYPES[contract.JOINT_STATES], "/eha_bench/state", contract.QOS)
node.create_subscription(contract.TYPES[contract.VOLTAGE_COMMAND], "/eha_bench/command",
                         lambda d: answers.append(contract.voltage_of(d)), contract.QOS, raw=True)
state = PlantState(*[0.0] * 10)
def tick(k):
    if work:  # the plant's step with the last answer
        plant.step(1e-3, answers[-1][1] if answers else 0.0, 0.0)
    pub.publish(contract.joint_state_message(plant.state if work else state, round(k * 1e6), 1e-3, 0.2))
    end = time.monotonic() + 1.0
    while (not answers or answers[-1][0] != round(k * 1e6)) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    return answers and answers[-1][0] == round(k * 1e6)
deadline = time.monotonic() + 60
while not tick(0):  # discovery: until the first answer comes back
    assert time.monotonic() < deadline, "no echo"
t0 = time.perf_counter()
for k in range(1, n + 1):
    assert tick(k), f"tick {k} not answered"
print(n * 1e-3 / (time.perf_counter() - t0))
"""


def bare_roundtrip_rtf(ticks: int = 5000, work: bool = False) -> float:
    """Real-time factor of the lockstep handshake alone: two bare rclpy processes, one
    publishing a JointState state and waiting for the JointState command that answers it, the
    other answering at once (the same types, QoS and executor as the nodes; no model, no
    controller, no /clock, no load): the DDS floor under lockstep_rtf_multiprocess. With
    `work`, the first steps the model and the second runs the controller's law, in the same
    handshake: the floor of any lockstep in which the step and the law take turns."""
    import subprocess
    import sys

    env, mode = node_env(), "work" if work else "bare"
    echo = subprocess.Popen([sys.executable, "-c", ROUNDTRIP, "echo", "0", mode], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, "-c", ROUNDTRIP, "drive", str(ticks), mode], env=env,
                             capture_output=True, text=True, check=True, timeout=300)
    finally:
        echo.kill()
        echo.wait()
    return float(out.stdout.split()[-1])


TAKER = """
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from eha_msgs_py import contract
rclpy.init()
node = rclpy.create_node("eha_bench_taker")
subs = []
for t in contract.STATE_TOPICS + (contract.VOLTAGE_COMMAND, contract.EXTERNAL_FORCE, contract.CLOCK):
    contract.TYPES[t].__class__.__import_type_support__()
    qos = contract.QOS_KEEP.get_c_qos_profile()
    subs.append((_rclpy.Subscription(node.handle, contract.TYPES[t], t, qos), contract.TYPES[t]))
ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, node.context.handle)
while True:
    ws.clear_entities()
    for h, _ in subs:
        ws.add_subscription(h)
    ws.wait(50_000_000)
    for h, cls in subs:
        while h.take_message(cls, True) is not None:
            pass
"""


def lockstep_taken() -> float:
    """lockstep_multiprocess with a bare process taking every topic the recorder records and
    keeping nothing (the recorder's intake, no disk, no receipts): what the plant's publishing
    to a second reader of everything costs by itself, the floor under lockstep_rtf_recorded."""
    import subprocess
    import sys

    taker = subprocess.Popen([sys.executable, "-c", TAKER], env=node_env(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        return lockstep_multiprocess("events")
    finally:
        taker.kill()
        taker.wait()


def run_ros_bench() -> dict[str, float]:
    # interleaved, against the drift of a shared machine: the ratios are the figures
    first, recorded, taken = lockstep_multiprocess("events"), lockstep_multiprocess(
        "events", record=True), lockstep_taken()
    floor, single = bare_roundtrip_rtf(), lockstep_multiprocess("single")
    worked = bare_roundtrip_rtf(work=True)
    events = (first + lockstep_multiprocess("events")) / 2
    return {"lockstep_rtf_inprocess": round(lockstep_inprocess(5.0), 2),
            "lockstep_rtf_multiprocess": round(events, 2),
            "lockstep_rtf_recorded": round(recorded, 2),
            "recorded_over_multiprocess": round(recorded / events, 2),
            "lockstep_rtf_all_taken": round(taken, 2),
            "all_taken_over_multiprocess": round(taken / events, 2),
            "lockstep_rtf_multiprocess_single_executor": round(single, 2),
            "events_over_single_executor": round(events / single, 2),
            "bare_roundtrip_rtf": round(floor, 2),
            "lockstep_over_bare_roundtrip": round(events / floor, 2),
            "roundtrip_with_work_rtf": round(worked, 2),
            "roundtrip_with_work_over_bare": round(worked / floor, 2),
            "lockstep_over_roundtrip_with_work": round(events / worked, 2),
            **realtime_periods(),
            "bare_loop_overruns": bare_loop_overruns()}
