"""`eha fit BAG --free KEYS`: plant parameters estimated from a recorded actuator.

Reads the run of the bag (its tick topics: joint states, pressures, voltage commands, and the
external force), fits the free keys of `eha_plant` (`experiments.fit`), writes the params file
with the fitted values (one that `plant_node` loads as it is) and a PNG of the measured and the
fitted signals, and returns the result for the command line to print.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from eha_sim.bags.reference import trajectories  # noqa: E402
from eha_sim.errors import FitError
from eha_sim.experiments.fit import FitResult, Record, Replay, fit  # noqa: E402
from eha_sim.model.params import load_params, write_ros_file  # noqa: E402

_UNITS = {"position": ("mm", 1e3), "velocity": ("mm/s", 1e3), "p1": ("MPa", 1e-6),
          "p2": ("MPa", 1e-6), "motor_speed": ("rad/s", 1.0)}


def read_record(bag: Path | str, actuator: str | None = None) -> Record:
    """The run of one actuator of a bag as a Record (FitError naming what is missing)."""
    runs = trajectories(bag, holes=True)
    name = (actuator or "").strip("/")
    if name not in runs:
        if actuator is None and len(runs) > 1:
            raise FitError(f"{bag}: holds the actuators {sorted(runs)}; name one (--actuator)")
        if actuator is not None:
            raise FitError(f"{bag}: no actuator {actuator!r}; it holds {sorted(runs)}")
        name = next(iter(runs))
    data = runs[name].data
    if "voltage" not in data:
        raise FitError(f"{bag}: no voltage commands (/eha/voltage_command) at the recorded "
                       "states: the fit replays them")
    return Record.from_columns(data)  # no /eha/external_force: no load (force 0)


def run_fit(bag, free: list[str], params_file=None, out="fitted.yaml", figure=None,
            actuator=None, segment: float = 0.2, settle: float = 0.01) -> FitResult:
    record = read_record(bag, actuator)
    start = load_params(params_file)
    result = fit(record, start, free, segment, settle)
    write_ros_file(params_file, out, "eha_plant", {e.key: e.value for e in result.estimates},
                   f"Written by `eha fit {bag}`: the params file with the fitted eha_plant "
                   f"values of {', '.join(free)}.")
    if figure:
        draw(record, start, result, free, segment, settle, Path(figure))
    return result


def draw(record: Record, start, result: FitResult, free, segment, settle, path: Path) -> None:
    """Measured, start and fitted signals, one panel per signal."""
    replay = Replay(record, start, free, segment, settle)
    before, after = replay.simulate(start), replay.simulate(result.params)
    names = list(replay.signals)
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.2 * len(names)), sharex=True)
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        unit, k = _UNITS[name]
        ax.plot(record.t, record.measured[name] * k, color="0.6", lw=0.8, label="measured")
        ax.plot(record.t, before[name] * k, ":", color="tab:red", lw=1, label="start values")
        ax.plot(record.t, after[name] * k, color="tab:blue", lw=1, label="fitted")
        ax.set_ylabel(f"{name} ({unit})")
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    fig.suptitle(f"eha fit: {', '.join(free)} (segments of {segment} s from the measured state)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
