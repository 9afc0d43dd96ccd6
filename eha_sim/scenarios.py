"""The paper's scenarios (config/scenarios.yaml): definitions, runs and metrics.

Each scenario has a `kind` that names its measures; each measure function returns plain
numbers (SI) and `claims` returns the paper's statements checked against them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from eha_controller import PidConfig, PositionController
from eha_controller.pid import CONTROLLER_NODE_KEYS

from .closed_loop import Trajectory, run_closed_loop
from .linear_model import LinearEhaPlant
from .params import PLANT_MODELS, config_dir, load_params, read_ros_params
from .plant import EhaPlant
from .profiles import Profile

KINDS = ("step_load", "pressure", "low_velocity", "tracking")


@dataclass(frozen=True)
class Run:
    """One run of a scenario: what it overrides of the plant and the controller."""

    name: str
    model: str = "nonlinear"
    plant: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    name: str
    figure: str
    title: str
    kind: str
    duration: float
    control_period: float
    setpoint: Profile
    load: Profile
    runs: tuple[Run, ...]
    controller: dict[str, Any] = field(default_factory=dict)
    plant: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"scenario {self.name}: kind={self.kind!r} must be one of {KINDS}")
        if not (self.duration > 0 and self.control_period > 0):
            raise ValueError(f"scenario {self.name}: duration and control_period must be > 0 s")
        for run in self.runs:
            if run.model not in PLANT_MODELS:
                raise ValueError(
                    f"scenario {self.name}, run {run.name}: model must be one of {PLANT_MODELS}")


def load_scenarios(path: Path | str | None = None) -> dict[str, Scenario]:
    """All scenarios of a scenarios file (default: config/scenarios.yaml)."""
    path = Path(path or config_dir() / "scenarios.yaml")
    with path.open() as fh:
        doc = yaml.safe_load(fh)
    out = {}
    for name, spec in doc.items():
        spec = dict(spec)
        try:
            runs = tuple(Run(name=r, **(v or {})) for r, v in spec.pop("runs").items())
            out[name] = Scenario(
                name=name, runs=runs, setpoint=Profile.from_dict(spec.pop("setpoint", None)),
                load=Profile.from_dict(spec.pop("load", None)), **spec)
        except (TypeError, KeyError) as exc:
            raise ValueError(f"{path}: scenario {name}: {exc}") from None
    return out


def controller_config(overrides: dict[str, Any], params_file: Path | str | None = None) -> PidConfig:
    """PidConfig from the eha_controller section of a params file, with overrides."""
    values = read_ros_params(params_file or config_dir() / "eha.yaml", "eha_controller")
    for key in CONTROLLER_NODE_KEYS:
        values.pop(key, None)
    values.update(overrides)
    return PidConfig.from_dict(values)


def build(scenario: Scenario, run: Run, params_file: Path | str | None = None):
    """(plant, controller) of one run."""
    params = load_params(params_file, **{**scenario.plant, **run.plant})
    plant = LinearEhaPlant(params) if run.model == "linear" else EhaPlant(params)
    config = controller_config({**scenario.controller, **run.controller}, params_file)
    return plant, PositionController(config)


def run_scenario(scenario: Scenario, params_file: Path | str | None = None) -> dict[str, Trajectory]:
    """Trajectories of all runs of a scenario, by run name."""
    out = {}
    for run in scenario.runs:
        plant, controller = build(scenario, run, params_file)
        out[run.name] = run_closed_loop(plant, controller, scenario.setpoint, scenario.load,
                                        scenario.duration, scenario.control_period)
    return out


# --- measures -------------------------------------------------------------------------


def _last_exit(t: np.ndarray, outside: np.ndarray, t0: float) -> float:
    """Time after t0 from which `outside` stays False (inf if it never settles)."""
    idx = np.nonzero(outside)[0]
    if len(idx) == 0:
        return 0.0
    if idx[-1] == len(t) - 1:
        return float("inf")
    return float(t[idx[-1] + 1] - t0)


def step_load_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    t, x, sp = tr["t"], tr["position"], tr["setpoint"]
    step, t_load = s.setpoint.value, s.load.start
    band = s.metrics["settle_band"] * abs(step)
    pre = t < t_load
    reached = x >= 0.9 * step
    rise = t[np.argmax(reached)] - t[np.argmax(x >= 0.1 * step)] if reached.any() else float("inf")
    post = ~pre
    err = x - sp
    return {
        "rise_time_s": float(rise),
        "overshoot_pct": float(max(0.0, (x[pre].max() - step) / step * 100)),
        "settling_time_s": _last_exit(t[pre], np.abs(err[pre]) > band, s.setpoint.start),
        "load_deviation_m": float(np.abs(err[post]).max()),
        "load_recovery_s": _last_exit(t[post], np.abs(err[post]) > band, t_load),
        "final_error_m": float(abs(err[-1])),
        "settle_band_m": band,
    }


def pressure_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    t0, t1 = s.metrics["ripple_window"]
    after = tr["t"] >= s.metrics["load_time"]
    load_p = tr["p1"] - tr["p2"]
    return {
        "ripple_pa": float(np.ptp(load_p[tr.window(t0, t1)])),
        "min_p1_pa": float(tr["p1"][after].min()),
        "min_p2_pa": float(tr["p2"][after].min()),
        "max_p1_pa": float(tr["p1"][after].max()),
        "p_acc_pa": float(tr["p_acc"][0]),
    }


def low_velocity_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    v_ramp = s.metrics["ramp_speed"]
    settled = tr["t"] >= s.duration / 4  # past the start-up transient
    v = tr["velocity"][settled]
    fast = np.abs(v) > 10 * v_ramp
    return {
        "mean_velocity_mps": float(v.mean()),
        "peak_velocity_mps": float(np.abs(v).max()),
        "velocity_std_mps": float(v.std()),
        "slip_events": int(np.count_nonzero(fast[1:] & ~fast[:-1])),
        "stick_fraction": float(np.mean(np.abs(v) < 0.1 * v_ramp)),
    }


def tracking_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    e = tr["setpoint"] - tr["position"]
    return {"rms_error_m": float(np.sqrt(np.mean(e**2))), "max_error_m": float(np.abs(e).max())}


MEASURES = {"step_load": step_load_metrics, "pressure": pressure_metrics,
            "low_velocity": low_velocity_metrics, "tracking": tracking_metrics}


def evaluate(s: Scenario, trajectories: dict[str, Trajectory]) -> dict[str, dict[str, float]]:
    """Metrics of each run, by run name."""
    return {name: MEASURES[s.kind](s, tr) for name, tr in trajectories.items()}


def claims(s: Scenario, m: dict[str, dict[str, float]]) -> list[tuple[str, bool]]:
    """The paper's statements for this scenario, each with whether the metrics bear it out."""
    if s.kind == "step_load":
        r = m["nonlinear"]
        t_left = s.duration - s.load.start
        return [
            ("the 10 mm step settles before the load is applied", r["settling_time_s"] < s.load.start),
            ("the deviation under the 10 kN load recovers into the settle band",
             r["load_recovery_s"] < t_left),
        ]
    if s.kind == "pressure":
        nl, lin = m["with_refeeding"], m["linear"]
        p_ac = nl["p_acc_pa"]
        return [
            ("the refeeding circuit reduces the pressure ripple", nl["ripple_pa"] < lin["ripple_pa"]),
            ("with refeeding the low side stays near P_ac (>= 0.8 P_ac)", nl["min_p2_pa"] >= 0.8 * p_ac),
            ("the linear model's low side goes far below (< 0 Pa absolute)", lin["min_p2_pa"] < 0.0),
        ]
    if s.kind == "low_velocity":
        v_ramp = s.metrics["ramp_speed"]
        st, vi = m["stribeck"], m["viscous_only"]
        return [
            ("Stribeck friction makes the velocity oscillate (peak > 10x ramp speed, >= 3 slips)",
             st["peak_velocity_mps"] > 10 * v_ramp and st["slip_events"] >= 3),
            ("without Stribeck friction the ramp is followed smoothly (peak < 2x ramp speed)",
             vi["peak_velocity_mps"] < 2 * v_ramp),
        ]
    fx, gv = m["fixed"], m["gain_variable"]
    return [("the gain-variable PID cuts the RMS tracking error by at least 30 %",
             gv["rms_error_m"] <= 0.7 * fx["rms_error_m"])]
