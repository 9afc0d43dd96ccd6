"""Run a scenario with the three nodes as separate processes over topics (`eha ros`), and
record the reference bags so (`eha bags`).

Each run of the scenario becomes one params file (the three node sections of config/eha.yaml
with the run's overrides, the scenario's setpoint as the controller's scripted setpoint and its
load as the load node's profile); the nodes are started from their installed commands with
`--ros-args --params-file`, in lockstep, and this process records the state topics with a probe
node until the plant's stop_time.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import yaml

from eha_msgs_py import topics
from eha_sim.bags.io import bag_index, merge_bags, recorded_losses
from eha_sim.bags.reference import bag_specs, bags_dir
from eha_sim.experiments.closed_loop import Trajectory
from eha_sim.experiments.scenarios import Run, Scenario, load_scenarios
from eha_sim.model.params import config_dir, read_ros_params

NODES = ("plant_node", "controller_node", "load_node")
RECORDER_END_S = 10.0  # at most this long for the recorders to hold the last tick
RECORDER_START_S = 60.0  # at most this long for a recorder to start before the other nodes
# What a scenario's bag holds: the state, the pressures, the commands and the load.
RECORDED = [*topics.STATE_TOPICS, topics.VOLTAGE_COMMAND, topics.EXTERNAL_FORCE,
            topics.INJECTED_FAULTS]
# one message a tick (the load is announced where it changes)
TICK_RECORDED = [*topics.STATE_TOPICS, topics.VOLTAGE_COMMAND]


def rss_mb(pid: int | str = "self") -> float:
    """Resident memory (MB) of a process now (not its peak); NaN once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except FileNotFoundError:
        pass
    return float("nan")


def node_env() -> dict:
    """The environment of a node process: DDS on this host, the ament prefix set."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


def executable(name: str) -> str:
    """An installed node command: beside this Python (a venv), else on PATH."""
    here = Path(sys.executable).with_name(name)
    found = str(here) if here.exists() else shutil.which(name)
    if not found:
        raise FileNotFoundError(f"{name} is not installed here (in a ROS workspace: ros2 run eha {name})")
    return found


def params_for(s: Scenario, run: Run, params_file: Path | str | None = None,
               record: Path | None = None) -> dict:
    """The ROS params document of one run (with a bag recorder when `record` is a path)."""
    src = params_file or config_dir() / "eha.yaml"
    plant = read_ros_params(src, "eha_plant")
    # the graph is known: tick 0 waits for its state subscribers (the controller, the probe of
    # run_over_ros, the recorder) and its recorders (the probe, the recorder), not for
    # discovery_time
    plant.update({**s.plant, **run.plant, "stop_time": s.duration, "model": run.model,
                  "rate": 1.0 / s.control_period, "clock_mode": "lockstep", "discovery_time": 0.0,
                  "start_subscribers": 2 + bool(record), "start_recorders": 1 + bool(record)})
    ctrl = read_ros_params(src, "eha_controller")
    ctrl.update({**s.controller, **run.controller, "rate": 1.0 / s.control_period,
                 "setpoint": asdict(s.setpoint), "use_sim_time": True})
    load = read_ros_params(src, "eha_load")
    load.update({"profile": asdict(s.load), "use_sim_time": True})
    doc = {"eha_plant": {"ros__parameters": plant}, "eha_controller": {"ros__parameters": ctrl},
           "eha_load": {"ros__parameters": load}}
    if record:
        rec = read_ros_params(src, "eha_bag_recorder")
        rec.update({"output": str(record), "topics": RECORDED, "compress": True, "use_sim_time": True})
        doc["eha_bag_recorder"] = {"ros__parameters": rec}
    return doc


def start_nodes(params_path: Path, env: dict, log_dir: Path, names=NODES) -> list[subprocess.Popen]:
    """Start the named node commands: a recorder first, the others once it records (a cold
    start, the first in a fresh venv, can take longer than the plant's discovery_time, and
    tick 0 would go without it), the plant last (its first tick then finds the others)."""
    procs = []
    for name in sorted(names, key=lambda n: (n != "bag_recorder", n == "plant_node")):
        path = log_dir / f"{name}.log"
        log = open(path, "w")  # noqa: SIM115 - closed with the process
        procs.append(subprocess.Popen([executable(name), "--ros-args", "--params-file", str(params_path)],
                                      env=env, stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + RECORDER_START_S
        while name == "bag_recorder" and "recording [" not in path.read_text() and \
                procs[-1].poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    return procs


def stop_nodes(procs: list[subprocess.Popen], timeout: float = 5.0) -> list[int]:
    """SIGINT (a clean shutdown), then SIGKILL after `timeout`; the exit codes."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append(p.wait())
    return codes


def held_counts(plant_log: str, probe: int, bag: Path | None) -> dict[str, int]:
    """What a run holds, by the plant's own count: `plant` ticks published (from its log),
    `probe` complete samples, and the messages of each recorded topic in the bag."""
    m = re.search(r"after (\d+) ticks", plant_log)
    held = {"plant": int(m.group(1)) + 1 if m else 0, "probe": probe}
    if bag is not None:
        held.update({t: n for t, (_, n) in bag_index(bag)[0].items()})
        held["recorder_lost"] = sum(n for _, n, _, _ in recorded_losses(bag))
    return held


def missing(held: dict[str, int], silent: dict[str, int] | None = None) -> dict[str, int]:
    """Per probe and per topic with one message a tick: how many of the plant's ticks lack
    (but for the `silent` ticks it did not send for a sensor dropout, per topic)."""
    silent = silent or {}
    out = {k: held["plant"] - silent.get(k, 0) - n for k, n in held.items()
           if (k == "probe" or k in TICK_RECORDED) and n != held["plant"] - silent.get(k, 0)}
    if held.get("recorder_lost"):
        out["recorder_lost"] = held["recorder_lost"]
    return out


def silent_counts(probe, ticks: int, dt_ns: int) -> dict[str, int]:
    """The ticks of each recorded topic, and of the probe's complete samples, that a sensor
    dropout left unsent."""
    if not probe.silences.spans:  # no dropout: nothing to count
        return {}
    stamps = [k * dt_ns for k in range(ticks)]
    out = {t: sum(probe.silences.silent(t, ns) for ns in stamps) for t in TICK_RECORDED}
    out["probe"] = sum(map(probe.unsent, stamps))
    return out


def run_over_ros(s: Scenario, run: Run, params_file=None, timeout: float = 300.0,
                 record: Path | None = None) -> tuple[Trajectory, float, dict[str, int]]:
    """(recorded trajectory, real-time factor, what was held) of one run with the nodes as
    processes; with `record`, a bag_recorder process records the run into a bag at that path.

    The real-time factor is simulated time over the wall time from the first state received
    to the last (node start-up excluded); what was held is `held_counts`, with under "silent"
    what sensor dropouts left unsent (`silent_counts`)."""
    import rclpy
    from rclpy.context import Context

    from eha_msgs_py.node_main import make_executor
    from eha_sim.tools.probe import StateProbe

    env = node_env()
    with tempfile.TemporaryDirectory(prefix="eha_ros_") as tmp:
        path = Path(tmp) / "params.yaml"
        path.write_text(yaml.safe_dump(params_for(s, run, params_file, record)))
        ctx = Context()
        rclpy.init(context=ctx, domain_id=int(env.get("ROS_DOMAIN_ID", "0")))
        ex = make_executor(ctx)
        probe = StateProbe(context=ctx, pressures=s.kind in ("pressure", "fault"), voltage=False)
        ex.add_node(probe)
        last_ns = round(s.duration * 1e9)
        names = NODES + ("bag_recorder",) if record else NODES
        procs = start_nodes(path, env, Path(tmp), names)
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
                # the last tick in, or known not sent (a dropout to the end: receipt.py)
                if probe.complete(last_ns) or probe.receipt.holds_before() > last_ns:
                    break
                dead = [p.args[0] for p in procs if p.poll() is not None]
                if dead:
                    logs = {d: (Path(tmp) / f"{Path(d).name}.log").read_text()[-2000:] for d in dead}
                    raise RuntimeError(f"node(s) {dead} exited early: {logs}")
            else:
                raise TimeoutError(f"{s.name}/{run.name}: no end of run within {timeout} s")
            wall = (probe.last_wall or 0.0) - (probe.first_wall or 0.0)
            rtf = s.duration / wall if wall > 0 else float("nan")
            # the recorder's receipt says when it holds the last tick (the handshake lets it
            # be up to WINDOW ticks behind); its stop then writes what it holds
            end = time.monotonic() + RECORDER_END_S
            while record and not probe.recorders_hold(last_ns) and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
        finally:
            stop_nodes(procs)
            ex.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)
        tr = probe.trajectory()
        held = held_counts((Path(tmp) / "plant_node.log").read_text(), len(tr["t"]), record)
        held["silent"] = silent_counts(probe, held["plant"], round(s.control_period * 1e9))
    tr.data["setpoint"] = np.array([s.setpoint(t) for t in tr["t"]])
    return tr, rtf, held


def make_reference_bags(out: Path | None = None, log=print) -> dict[str, Path]:
    """Record every reference bag anew (replacing the old one); the paths by name."""
    out = Path(out or bags_dir())
    scenarios = load_scenarios()
    made = {}
    for name, spec in bag_specs().items():
        s = scenarios[spec["scenario"]]
        runs = {r.name: r for r in s.runs}
        with tempfile.TemporaryDirectory(prefix="eha_bags_") as tmp:
            recorded = {}
            for run_name in spec["runs"]:
                recorded[run_name] = Path(tmp) / run_name
                _, rtf, held = run_over_ros(s, runs[run_name], record=recorded[run_name])
                lacking = missing(held, held.pop("silent"))
                if lacking:
                    raise RuntimeError(f"{name}: {s.name}/{run_name} misses {lacking}")
                log(f"{name}: recorded {s.name}/{run_name} at {rtf:.2f}x real time")
            dest = out / name
            if dest.exists():
                shutil.rmtree(dest)
            if len(recorded) == 1:
                shutil.move(str(next(iter(recorded.values()))), dest)
            else:
                merge_bags({f"/{r}": p for r, p in recorded.items()}, dest)
        made[name] = dest
    return made
