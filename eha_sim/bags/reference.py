"""Reference bags of the paper's scenarios (config/bags.yaml): made over ROS, read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from eha_msgs_py import topics
from eha_msgs_py.dropouts import FRAMES, TOPIC_CHANNEL, Silences, faults_of, unsent_values
from eha_sim.bags.io import BagError, check_grid, check_recorded, read_messages
from eha_sim.experiments.closed_loop import Trajectory
from eha_sim.experiments.scenarios import Scenario, load_scenarios
from eha_sim.model.params import config_dir

_PRESSURES = {t: c for t, c in TOPIC_CHANNEL.items() if t != topics.MOTOR_CURRENT}


def bag_specs(path: Path | str | None = None) -> dict[str, dict]:
    with Path(path or config_dir() / "bags.yaml").open() as fh:
        return yaml.safe_load(fh)


def bags_dir() -> Path:
    return config_dir().parent / "bags"


def run_bag_name(scenario: str, run: str) -> str:
    """Folder name of one recorded run (`eha ros --record DIR`)."""
    return f"{scenario}__{run}"


def load_run(folder: Path | str, scenario: str, run: str) -> Trajectory:
    """One run from a folder of bags: a recording of `eha ros --record`, or the reference bags."""
    folder = Path(folder)
    s = load_scenarios()[scenario]
    single = folder / run_bag_name(scenario, run)
    if single.is_dir():
        return trajectories(single, s)[""]
    for name, spec in bag_specs().items():
        if spec["scenario"] == scenario and run in spec["runs"]:
            runs = trajectories(folder / name, s)
            return runs["" if len(spec["runs"]) == 1 else run]
    raise BagError(f"{folder}: no bag of {scenario}/{run}")


def trajectories(path: Path | str, s: Scenario | None = None) -> dict[str, Trajectory]:
    """The runs of a bag as Trajectories (by run name; "" for a bag of one run).

    Columns: t, position, velocity, motor_angle, motor_speed from /eha/joint_states, the
    pressures, voltage (the command answering each state), force (the load in force at each
    tick) and, given the scenario, its setpoint. What the plant did not send for a sensor
    dropout (its ground truth in the bag says when, eha_msgs_py/dropouts.py) is NaN; a tick
    without any joint state is not a row."""
    check_recorded(path)
    rows: dict[str, dict[int, dict[str, float]]] = {}
    forces: dict[str, list[tuple[int, float]]] = {}
    stamps_of: dict[str, list[int]] = {}  # per topic with one message a tick
    silences: dict[str, Silences] = {}
    for topic, t_ns, msg in read_messages(path):
        # a merged bag has /RUN/eha/..., one recorded in a namespace /NS/eha/...
        run, base = topics.namespace_of(topic).strip("/"), topics.contract_name(topic)
        if base in topics.TICK_TOPICS:
            stamps_of.setdefault(topic, []).append(t_ns)
        if base == topics.INJECTED_FAULTS:
            silences.setdefault(run, Silences()).truth(*faults_of(msg))
            continue
        row = rows.setdefault(run, {}).setdefault(t_ns, {})
        if base == topics.JOINT_STATES:
            row.update(_joints(msg))
        elif base in _PRESSURES:
            row[_PRESSURES[base]] = msg.fluid_pressure
        elif base == topics.VOLTAGE_COMMAND:
            row["voltage"] = msg.effort[0]
        elif base == topics.EXTERNAL_FORCE:
            forces.setdefault(run, []).append((t_ns, msg.wrench.force.x))
    if not rows:
        raise BagError(f"{path}: no EHA topics in this bag")
    for topic, stamps in stamps_of.items():
        if len(stamps) < 2:
            continue
        period = round(s.control_period * 1e9) if s is not None else int(np.median(np.diff(stamps)))
        sil = silences.get(topics.namespace_of(topic).strip("/"))
        base = topics.contract_name(topic)
        check_grid(path, topic, stamps, period, None if sil is None else (
            lambda t, b=base, sil=sil: sil.silent(b, t)))
    out = {}
    for run, by_t in rows.items():
        stamps = sorted(t for t, r in by_t.items() if "motor_angle" in r)
        data = columns(by_t, stamps, silences.get(run, Silences()))
        announced = sorted(forces.get(run, []))
        if announced:
            at = np.searchsorted([a for a, _ in announced], stamps, side="right") - 1
            data["force"] = np.where(at >= 0, np.array([f for _, f in announced])[np.maximum(at, 0)], 0.0)
        if s is not None:
            data["setpoint"] = np.array([s.setpoint(t) for t in data["t"]])
        out[run] = Trajectory(data)
    return out


def columns(by_t: dict[int, dict[str, float]], stamps: list[int], silences: Silences
            ) -> dict[str, np.ndarray]:
    """t (s) and the columns every row at `stamps` (ns) has, or did not get for a sensor
    dropout (NaN there)."""
    have = [set(by_t[t]) | unsent_values(silences.dropped(t)) for t in stamps]
    cols = set.intersection(*have) if have else set()
    data = {"t": np.array(stamps, dtype=float) * 1e-9}
    data.update({c: np.array([by_t[t].get(c, np.nan) for t in stamps]) for c in cols})
    return data


def _joints(msg) -> dict[str, float]:
    """The piston's and the motor's values of a joint state (NaN for a joint left out)."""
    out = dict.fromkeys(_JOINT_COLUMNS, np.nan)
    for i, name in enumerate(msg.name):
        for joint, (pos, vel) in FRAMES.items():
            if name.endswith(joint):
                out[pos], out[vel] = msg.position[i], msg.velocity[i]
    return out


_JOINT_COLUMNS = [c for pair in FRAMES.values() for c in pair]  # the channels are the columns
