"""Reference bags of the paper's scenarios (config/bags.yaml): made over ROS, read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from eha_msgs_py import topics
from eha_msgs_py.dropouts import FRAMES, TOPIC_CHANNEL, Silences, faults_of, unsent_values
from eha_sim.bags.io import bag_index, check_grid, check_recorded, read_messages
from eha_sim.errors import BagError, GridError
from eha_sim.experiments.closed_loop import Trajectory
from eha_sim.experiments.scenarios import Scenario, load_scenarios
from eha_sim.experiments.ticks import anchor, place, place_holes, tick_period
from eha_sim.model.params import config_dir

_PRESSURES = {t: c for t, c in TOPIC_CHANNEL.items() if t != topics.MOTOR_CURRENT}
_READ = {topics.JOINT_STATES, *_PRESSURES, topics.VOLTAGE_COMMAND, topics.EXTERNAL_FORCE,
         topics.APPLIED_INPUT}
_TAKEN = _READ | {topics.INJECTED_FAULTS}  # what trajectories() reads of a bag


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
    return load_runs(folder, scenario, [run])[run]


def load_runs(folder: Path | str, scenario: str, runs) -> dict[str, Trajectory]:
    """Runs of one scenario by name (`load_run`), each bag read once."""
    folder, s, out = Path(folder), load_scenarios()[scenario], {}
    for run in runs:
        if run in out:
            continue
        single = folder / run_bag_name(scenario, run)
        if single.is_dir():
            out[run] = trajectories(single, s)[""]
            continue
        name, spec = next(((n, sp) for n, sp in bag_specs().items()
                           if sp["scenario"] == scenario and run in sp["runs"]), (None, None))
        if spec is None:
            raise BagError(f"{folder}: no bag of {scenario}/{run}")
        got = trajectories(folder / name, s)
        for r in spec["runs"]:
            key = "" if len(spec["runs"]) == 1 else r
            if key in got:
                out.setdefault(r, got[key])
        if run not in out:
            raise BagError(f"{folder / name}: no run {run} in this bag")
    return {r: out[r] for r in runs}


def trajectories(path: Path | str, s: Scenario | None = None, holes: bool = False
                 ) -> dict[str, Trajectory]:
    """The runs of a bag as Trajectories (by run name; "" for a bag of one run).

    Columns: t (s) and t_ns (the stamps as they are, integer ns), position, velocity,
    motor_angle, motor_speed from /eha/joint_states, the pressures, voltage (the command
    answering each state), force (the load in force at each tick, held from its stamp) with
    force_age_ns (how old the force sample held there is, -1 before the first) and, given the scenario, its
    setpoint; where the bag has what the plant applied (/eha/applied_input: a real-time plant
    steps on a command that came late, the watchdog's 0 V, a held one), applied_voltage and
    applied_force (NaN at the rows it does not cover). Every message is taken at its
    header stamp, whatever the bag's timestamps (`ros2 bag record` files each by its receive
    time); the unstamped ones at their bag time. The
    joint states' stamps define the tick grid (`experiments.ticks`: the scenario's period, or
    the stamps' own, and JITTER), and each message joins the tick its stamp lies on. What the
    plant did not send for a sensor dropout (its ground truth in the bag says when,
    eha_msgs_py/dropouts.py) is NaN, as is a velocity the drive does not send; a tick without
    any joint state is not a row.

    A tick topic with a hole, or a stamp off its tick, is a BagError; with `holes` (the fit's
    reading: it leaves such ticks out) stamps are placed by `ticks.place_holes` (a late one on
    the tick it is late for, if free), one on a tick taken is left out, and the values a row
    lacks are NaN."""
    check_recorded(path)
    samples: dict[str, list[tuple[str, str, int, object]]] = {}  # run -> (topic, base, ns, msg)
    silences: dict[str, Silences] = {}
    wanted = [t for t in bag_index(path)[0] if topics.contract_name(t) in _TAKEN]
    for topic, bag_ns, msg in read_messages(path, wanted):
        # a merged bag has /RUN/eha/..., one recorded in a namespace /NS/eha/...
        run, base = topics.namespace_of(topic).strip("/"), topics.contract_name(topic)
        if base == topics.INJECTED_FAULTS:
            silences.setdefault(run, Silences()).truth(*faults_of(msg))
        elif base in _READ:
            samples.setdefault(run, []).append((topic, base, _stamp_ns(msg, bag_ns), msg))
    runs = {run: got for run, got in samples.items()
            if any(base == topics.JOINT_STATES for _, base, _, _ in got)}
    if not runs:
        raise BagError(f"{path}: no EHA joint states (/eha/joint_states) in this bag")
    period = None if s is None else round(s.control_period * 1e9)
    return {run: _trajectory(path, got, silences.get(run, Silences()), period, s, holes)
            for run, got in runs.items()}


def _trajectory(path, got, silences: Silences, period: int | None, s: Scenario | None,
                holes: bool = False) -> Trajectory:
    """One run's samples (topic, base, stamp ns, message) on the joint states' tick grid."""
    states = sorted({ns for _, base, ns, _ in got if base == topics.JOINT_STATES})
    by_topic: dict[str, list[tuple[str, int, object]]] = {}
    for topic, base, ns, msg in got:
        by_topic.setdefault(topic, []).append((base, ns, msg))
    rows: dict[int, dict[str, float]] = {}
    stamp_of: dict[int, int] = {}  # tick -> its joint state's stamp
    ticks_of: dict[str, list[int]] = {}  # per topic with one message a tick
    forces: list[tuple[int, float]] = []
    applied: dict[int, tuple[float, float]] = {}  # tick -> (V, N) applied from it on
    try:
        period = period or (tick_period(states) if len(states) > 1 else 1)
        t0 = anchor(states, period) if states else 0
        for topic, msgs in by_topic.items():
            if msgs[0][0] == topics.EXTERNAL_FORCE:  # announced ahead: held from its stamp on
                forces += [(ns, msg.wrench.force.x) for _, ns, msg in msgs]
                continue
            stamps = [ns for _, ns, _ in msgs]
            if holes:
                ticks = place_holes(stamps, t0, period, f"{topic}: a stamp")
            else:
                ticks = place(stamps, t0, period, f"{topic}: a stamp")
            ticks_of[topic] = ticks.tolist()
            for k, (base, ns, msg) in zip(ticks_of[topic], msgs, strict=True):
                if k < 0:  # off its tick, or on a tick taken (holes)
                    continue
                row = rows.setdefault(k, {})
                if base == topics.JOINT_STATES:
                    row.update(_joints(msg))
                    stamp_of[k] = ns
                elif base in _PRESSURES:
                    row[_PRESSURES[base]] = msg.fluid_pressure
                elif base == topics.APPLIED_INPUT:
                    applied[k] = _applied(msg)
                else:
                    row["voltage"] = msg.effort[0]
    except GridError as exc:
        raise BagError(f"{path}: {exc}") from None
    for topic, ticks in ticks_of.items():
        if len(ticks) > 1 and not holes:
            base = topics.contract_name(topic)
            check_grid(path, topic, sorted(t0 + k * period for k in set(ticks)), period,
                       lambda t, b=base: silences.silent(b, t))
    ticks = sorted(k for k, r in rows.items() if "motor_angle" in r)
    stamps = [stamp_of[k] for k in ticks]
    data = columns({stamp_of[k]: rows[k] for k in ticks}, stamps, silences, holes)
    data["t_ns"] = np.array(stamps, dtype=np.int64)
    if forces:
        forces.sort()
        at = np.searchsorted([a for a, _ in forces], stamps, side="right") - 1
        data["force"] = np.where(at >= 0, np.array([f for _, f in forces])[np.maximum(at, 0)], 0.0)
        sampled = np.array([a for a, _ in forces], dtype=np.int64)[np.maximum(at, 0)]
        data["force_age_ns"] = np.where(at >= 0, data["t_ns"] - sampled, -1)
    if applied:
        _take_applied(data, [applied.get(k) for k in ticks])
    if s is not None:
        data["setpoint"] = np.array([s.setpoint(t) for t in data["t"]])
    return Trajectory(data)


def _applied(msg) -> tuple[float, float]:
    """(V, N) of an applied input: the motor's and the piston's efforts."""
    by = {joint: e for name, e in zip(msg.name, msg.effort, strict=False)
          for joint in FRAMES if name.endswith(joint)}
    return by.get("motor", np.nan), by.get("piston", np.nan)


def _take_applied(data: dict, at: list) -> None:
    """The applied_voltage and applied_force columns (NaN at the rows without)."""
    data["applied_voltage"] = np.array([a[0] if a else np.nan for a in at])
    data["applied_force"] = np.array([a[1] if a else np.nan for a in at])


def _stamp_ns(msg, bag_ns: int) -> int:
    """A message's header stamp (the contract's time of it), else its bag timestamp."""
    header = getattr(msg, "header", None)
    return bag_ns if header is None else header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def columns(by_t: dict[int, dict[str, float]], stamps: list[int], silences: Silences,
            partial: bool = False) -> dict[str, np.ndarray]:
    """t (s) and the columns every row at `stamps` (ns) has, or did not get for a sensor
    dropout (NaN there); `partial`: every column any row has (NaN where a row lacks it)."""
    have = [set(by_t[t]) | unsent_values(silences.dropped(t)) for t in stamps]
    cols = (set.union if partial else set.intersection)(*have) if have else set()
    data = {"t": np.array(stamps, dtype=float) * 1e-9}
    data.update({c: np.array([by_t[t].get(c, np.nan) for t in stamps]) for c in cols})
    return data


def _joints(msg) -> dict[str, float]:
    """The piston's and the motor's values of a joint state (NaN for a joint left out, and for
    a value the drive does not send: JointState's arrays may be empty)."""
    out = dict.fromkeys(_JOINT_COLUMNS, np.nan)
    for i, name in enumerate(msg.name):
        for joint, (pos, vel) in FRAMES.items():
            if name.endswith(joint):
                out[pos] = msg.position[i] if i < len(msg.position) else np.nan
                out[vel] = msg.velocity[i] if i < len(msg.velocity) else np.nan
    return out


_JOINT_COLUMNS = [c for pair in FRAMES.values() for c in pair]  # the channels are the columns
