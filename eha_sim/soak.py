"""Soak run (`eha soak`, `make soak`): the real-time loop across processes for a bounded time
with random setpoints, random loads, bad messages and a controller killed and restarted.

Prints name=value lines: soak_ticks, soak_rejected_inputs, soak_clamped_inputs,
soak_faults_injected, soak_faults_survived (the plant alive and driven again by the restarted
controller within RECOVER_S), soak_nonfinite_states (must be 0), soak_rss_start_mb and
soak_rss_end_mb (of the plant process), soak_recovery_max_s (process start to commands back).
"""

from __future__ import annotations

import math
import random
import signal
import tempfile
import time
from pathlib import Path

import yaml

from .ros_run import node_env, start_nodes, stop_nodes

KILL_EVERY_S = 20.0  # a controller SIGKILL every so often
RECOVER_S = 30.0  # a restarted controller must be driving the plant again within this


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def run_soak(duration: float, seed: int = 1) -> dict[str, float]:
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from eha_msgs_py import contract as c
    from eha_msgs_py.node_main import make_executor
    from eha_msgs_py.probe import DiagnosticsProbe

    rng = random.Random(seed)
    env = node_env()
    doc = {"eha_plant": {"ros__parameters": {"clock_mode": "realtime", "command_timeout": 0.3}},
           "eha_controller": {"ros__parameters": {}}}
    out = {"soak_ticks": 0, "soak_rejected_inputs": 0, "soak_clamped_inputs": 0,
           "soak_faults_injected": 0, "soak_faults_survived": 0, "soak_nonfinite_states": 0}
    with tempfile.TemporaryDirectory(prefix="eha_soak_") as tmp:
        path = Path(tmp) / "params.yaml"
        path.write_text(yaml.safe_dump(doc))
        plant, ctrl = start_nodes(path, env, Path(tmp), names=("plant_node", "controller_node"))[::-1]
        ctx = Context()
        rclpy.init(context=ctx)
        ex = make_executor(ctx)
        probe = DiagnosticsProbe("eha_soak", context=ctx)
        ex.add_node(probe)

        def on_state(m):
            if not all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)):
                out["soak_nonfinite_states"] += 1

        probe.create_subscription(JointState, c.JOINT_STATES, on_state, c.QOS)
        cmd = probe.create_publisher(Float64, c.POSITION_COMMAND, c.QOS)
        force = probe.create_publisher(c.TYPES[c.EXTERNAL_FORCE], c.EXTERNAL_FORCE, c.QOS)
        volt = probe.create_publisher(JointState, c.VOLTAGE_COMMAND, c.QOS)

        def spin(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)

        def status(name="eha_plant: status"):
            return probe.status.get(name, {})

        try:
            spin(5.0)  # start-up
            rss_start = _rss_mb(plant.pid)
            t_end = time.monotonic() + duration
            next_kill = time.monotonic() + KILL_EVERY_S
            recoveries: list[float] = []
            while time.monotonic() < t_end:
                cmd.publish(Float64(data=rng.uniform(-0.04, 0.04)))
                force.publish(c.force_message(rng.uniform(-1.5e4, 1.5e4), c.to_stamp(0.0)))
                bad = rng.choice([float("nan"), float("inf"), 1e300, -5.0])
                cmd.publish(Float64(data=bad))
                force.publish(c.force_message(bad, c.to_stamp(0.0)))
                volt.publish(JointState(name=["rod"], effort=[bad]))
                spin(0.5)
                if time.monotonic() > next_kill and time.monotonic() < t_end - RECOVER_S:
                    out["soak_faults_injected"] += 1
                    ctrl.send_signal(signal.SIGKILL)
                    ctrl.wait()
                    spin(1.5)  # past command_timeout and one diagnostics period
                    probe.status.pop("eha_plant: status", None)  # only fresh reports count
                    ctrl = start_nodes(path, env, Path(tmp), names=("controller_node",))[0]
                    restarted = time.monotonic()
                    deadline = restarted + RECOVER_S
                    while time.monotonic() < deadline and status().get("watchdog") != "ok":
                        spin(0.2)
                    if status().get("watchdog") == "ok" and plant.poll() is None:
                        out["soak_faults_survived"] += 1
                        recoveries.append(time.monotonic() - restarted)
                    next_kill = time.monotonic() + KILL_EVERY_S
            spin(1.5)
            st = status()
            ctrl_st = status("eha_controller: status")
            out["soak_ticks"] = int(st.get("ticks", 0))
            out["soak_rejected_inputs"] = int(st.get("rejected_count", 0)) + int(
                ctrl_st.get("rejected_count", 0))
            out["soak_clamped_inputs"] = int(st.get("clamped_count", 0)) + int(
                ctrl_st.get("clamped_count", 0))
            out["soak_rss_start_mb"] = round(rss_start, 1)
            out["soak_rss_end_mb"] = round(_rss_mb(plant.pid), 1)
            out["soak_plant_alive"] = int(plant.poll() is None)
            out["soak_recovery_max_s"] = round(max(recoveries, default=0.0), 1)
        finally:
            stop_nodes([ctrl, plant])
            ex.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)
    return out
