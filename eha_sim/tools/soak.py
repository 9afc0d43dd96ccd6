"""Soak run (`eha soak`, `make soak`): the real-time loop across processes for a bounded time
with random setpoints, random loads, bad messages and a controller killed and restarted,
recorded all along by a bag_recorder process.

Prints name=value lines: soak_ticks, soak_rejected_inputs, soak_clamped_inputs,
soak_faults_injected, soak_faults_survived (the plant alive and driven again by the restarted
controller within RECOVER_S), soak_cut_off_restarts (restarted controllers that said their
states were silent, cut off by Fast DDS, and were started once more, each then given
RECOVER_S: docs/nodes.md),
soak_nonfinite_states (must be 0), soak_plant_alive,
soak_rss_start_mb and soak_rss_end_mb (of the plant process), soak_recovery_max_s (process
start to commands back), and of the recording: soak_recorder_alive, soak_bag_closed,
soak_recorded_messages, soak_bag_mb, soak_recording_missed (plant states published while the
recorder ran that are not in the bag, by the plant's own tick counts: must be 0),
soak_recorder_rss_start_mb and soak_recorder_rss_end_mb (memory flat over a long recording).
`passed` says whether the run meets all of that (MEMORY_GROWTH_MB for both memories).
"""

from __future__ import annotations

import math
import random
import signal
import tempfile
import time
from pathlib import Path

import yaml

from eha_sim.bags.io import bag_index, read_messages, read_raw
from eha_sim.tools.ros_run import node_env, rss_mb, start_nodes, stop_nodes

KILL_EVERY_S = 20.0  # a controller SIGKILL every so often
RECOVER_S = 30.0  # a restarted controller must be driving the plant again within this
MEMORY_GROWTH_MB = 20.0  # what the plant or the recorder may grow by over the run
TICK_SLACK = 2  # ticks a status and the states around it may differ by (separate threads)
CONTROLLER = "eha_controller: status"


def missed_states(bag: Path) -> int:
    """Plant states the bag lacks: between the first and the last plant status recorded, the
    plant counted `ticks` states published; the bag should hold as many stamped in between
    (less TICK_SLACK at each end, as the status and the tick thread run apart)."""
    reports = [(t, int(v.value)) for _, t, msg in read_messages(bag, ["/diagnostics"])
               for st in msg.status if st.name == "eha_plant: status"
               for v in st.values if v.key == "ticks"]
    if len(reports) < 2:
        return -1  # not known
    (t0, n0), (t1, n1) = min(reports), max(reports)
    got = sum(1 for *_, t, _ in read_raw(bag, ["/eha/joint_states"]) if t0 < t <= t1)
    return max(0, (n1 - n0) - got - TICK_SLACK)


def judge(out: dict) -> bool:
    """Whether a soak run passed."""
    return bool(out["soak_nonfinite_states"] == 0 and out["soak_plant_alive"]
                and out["soak_faults_survived"] == out["soak_faults_injected"]
                and out["soak_recorder_alive"] and out["soak_bag_closed"]
                and out["soak_recording_missed"] == 0
                and out["soak_rss_end_mb"] - out["soak_rss_start_mb"] < MEMORY_GROWTH_MB
                and out["soak_recorder_rss_end_mb"] - out["soak_recorder_rss_start_mb"]
                < MEMORY_GROWTH_MB)


def run_soak(duration: float, seed: int = 1) -> dict[str, float]:
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from eha_msgs_py import contract
    from eha_msgs_py.node_main import make_executor
    from eha_sim.tools.probe import DiagnosticsProbe

    rng = random.Random(seed)
    env = node_env()
    doc = {"eha_plant": {"ros__parameters": {"clock_mode": "realtime", "command_timeout": 0.3}},
           "eha_controller": {"ros__parameters": {}}}
    out = {"soak_ticks": 0, "soak_rejected_inputs": 0, "soak_clamped_inputs": 0,
           "soak_faults_injected": 0, "soak_faults_survived": 0, "soak_nonfinite_states": 0,
           "soak_plant_alive": 0, "soak_recorder_alive": 0, "soak_bag_closed": 0,
           "soak_recorded_messages": 0, "soak_recording_missed": -1, "soak_cut_off_restarts": 0}
    with tempfile.TemporaryDirectory(prefix="eha_soak_") as tmp:
        path, bag, logs = Path(tmp) / "params.yaml", Path(tmp) / "soak_bag", Path(tmp)
        doc["eha_bag_recorder"] = {"ros__parameters": {"output": str(bag)}}  # the whole contract
        path.write_text(yaml.safe_dump(doc))
        procs = {}  # name -> process; the plant starts last, so its first tick finds the others
        ctx = ex = probe = None
        try:
            for name in ("bag_recorder", "controller_node", "plant_node"):
                procs[name] = start_nodes(path, env, logs, names=(name,))[0]
            rec, plant = procs["bag_recorder"], procs["plant_node"]
            ctx = Context()
            rclpy.init(context=ctx)
            ex = make_executor(ctx)
            probe = DiagnosticsProbe("eha_soak", context=ctx)
            ex.add_node(probe)

            def on_state(m):
                if not all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)):
                    out["soak_nonfinite_states"] += 1

            probe.create_subscription(JointState, contract.JOINT_STATES, on_state, contract.QOS)
            cmd = probe.create_publisher(Float64, contract.POSITION_COMMAND, contract.QOS)
            force = contract.publisher(probe, contract.EXTERNAL_FORCE)
            volt = probe.create_publisher(JointState, contract.VOLTAGE_COMMAND, contract.QOS)

            def spin(seconds: float) -> None:
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.01)

            def status(name="eha_plant: status"):
                return probe.status.get(name, {})

            def alive() -> bool:
                return plant.poll() is None and rec.poll() is None

            spin(5.0)  # start-up
            rss_start, rec_rss_start = rss_mb(plant.pid), rss_mb(rec.pid)
            t_end = time.monotonic() + duration
            next_kill = time.monotonic() + KILL_EVERY_S
            recoveries: list[float] = []
            while time.monotonic() < t_end and alive():
                stamp = probe.get_clock().now().to_msg()
                cmd.publish(Float64(data=rng.uniform(-0.04, 0.04)))
                force.publish(contract.force_message(rng.uniform(-1.5e4, 1.5e4), stamp))
                bad = rng.choice([float("nan"), float("inf"), 1e300, -5.0])
                cmd.publish(Float64(data=bad))
                force.publish(contract.force_message(bad, stamp))
                volt.publish(JointState(name=["rod"], effort=[bad]))
                spin(0.5)
                if time.monotonic() > next_kill and time.monotonic() < t_end - RECOVER_S:
                    out["soak_faults_injected"] += 1
                    procs["controller_node"].send_signal(signal.SIGKILL)
                    procs["controller_node"].wait()
                    spin(1.5)  # past command_timeout and one diagnostics period
                    probe.status.pop("eha_plant: status", None)  # only fresh reports count
                    probe.status.pop(CONTROLLER, None)
                    procs["controller_node"] = start_nodes(path, env, logs, names=("controller_node",))[0]
                    restarted = time.monotonic()
                    deadline, again = restarted + RECOVER_S, False
                    while time.monotonic() < deadline and status().get("watchdog") != "ok":
                        spin(0.2)
                        if not again and plant.poll() is None and probe.silent(CONTROLLER):
                            # cut off by the middleware (docs/nodes.md): started once more,
                            # with RECOVER_S of its own
                            again = True
                            out["soak_cut_off_restarts"] += 1
                            stop_nodes([procs["controller_node"]])
                            spin(0.5)  # the stopped one's last statuses, then the new one's
                            probe.status.pop(CONTROLLER, None)
                            procs["controller_node"] = start_nodes(
                                path, env, logs, names=("controller_node",))[0]
                            deadline = time.monotonic() + RECOVER_S
                    if status().get("watchdog") == "ok" and plant.poll() is None:
                        out["soak_faults_survived"] += 1
                        recoveries.append(time.monotonic() - restarted)
                    next_kill = time.monotonic() + KILL_EVERY_S
            spin(1.5)
            st = status()
            ctrl_st = status(CONTROLLER)
            out["soak_ticks"] = int(st.get("ticks", 0))
            out["soak_rejected_inputs"] = int(st.get("rejected_count", 0)) + int(
                ctrl_st.get("rejected_count", 0))
            out["soak_clamped_inputs"] = int(st.get("clamped_count", 0)) + int(
                ctrl_st.get("clamped_count", 0))
            out["soak_plant_alive"] = int(plant.poll() is None)
            out["soak_recorder_alive"] = int(rec.poll() is None)
            out["soak_rss_start_mb"] = round(rss_start, 1)
            out["soak_rss_end_mb"] = round(rss_mb(plant.pid), 1)
            out["soak_recovery_max_s"] = round(max(recoveries, default=0.0), 1)
            out["soak_recorder_rss_start_mb"] = round(rec_rss_start, 1)
            out["soak_recorder_rss_end_mb"] = round(rss_mb(rec.pid), 1)
        finally:
            # the recorder first, with time to close a big bag; then the loop
            rec_code = stop_nodes([procs["bag_recorder"]], timeout=60.0) if "bag_recorder" in procs else []
            stop_nodes([p for n, p in procs.items() if n != "bag_recorder"])
            if ex is not None:
                ex.shutdown()
            if probe is not None:
                probe.destroy_node()
            if ctx is not None:
                rclpy.try_shutdown(context=ctx)
        out["soak_bag_closed"] = int(rec_code == [0] and (bag / "metadata.yaml").exists())
        if out["soak_bag_closed"]:
            out["soak_recorded_messages"] = sum(n for _, n in bag_index(bag)[0].values())
            out["soak_bag_mb"] = round(sum(f.stat().st_size for f in bag.iterdir()) / 2**20, 1)
            out["soak_recording_missed"] = missed_states(bag)
        else:  # what the recorder said, before its folder goes
            log = logs / "bag_recorder.log"
            tail = log.read_text().splitlines()[-20:] if log.exists() else []
            out["soak_recorder_log"] = " | ".join(tail)
    out["passed"] = int(judge(out))
    return out
