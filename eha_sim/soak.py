"""Soak run (`eha soak`, `make soak`): the real-time loop across processes for a bounded time
with random setpoints, random loads, bad messages and a controller killed and restarted,
recorded all along by a bag_recorder process.

Prints name=value lines: soak_ticks, soak_rejected_inputs, soak_clamped_inputs,
soak_faults_injected, soak_faults_survived (the plant alive and driven again by the restarted
controller within RECOVER_S), soak_nonfinite_states (must be 0), soak_rss_start_mb and
soak_rss_end_mb (of the plant process), soak_recovery_max_s (process start to commands back),
and of the recording: soak_recorded_messages, soak_recording_lost (must be 0), soak_bag_mb,
soak_recorder_rss_start_mb and soak_recorder_rss_end_mb (memory flat over a long recording).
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
        path, bag = Path(tmp) / "params.yaml", Path(tmp) / "soak_bag"
        doc["eha_bag_recorder"] = {"ros__parameters": {"output": str(bag)}}  # the whole contract
        path.write_text(yaml.safe_dump(doc))
        rec, ctrl, plant = start_nodes(path, env, Path(tmp),
                                       names=("bag_recorder", "controller_node", "plant_node"))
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
            rss_start, rec_rss_start = _rss_mb(plant.pid), _rss_mb(rec.pid)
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
            rec_st = status("eha_bag_recorder: status")
            out["soak_recording_lost"] = int(rec_st.get("lost_count", -1))
            out["soak_recorder_rss_start_mb"] = round(rec_rss_start, 1)
            out["soak_recorder_rss_end_mb"] = round(_rss_mb(rec.pid), 1)
        finally:
            stop_nodes([rec, ctrl, plant])
            ex.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)
        meta = bag / "metadata.yaml"  # written by the recorder as it closes the bag on its stop
        if meta.exists():
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            out["soak_recorded_messages"] = info["message_count"]
            out["soak_bag_mb"] = round(sum(f.stat().st_size for f in bag.iterdir()) / 2**20, 1)
    return out
