"""The paper's scenarios (config/scenarios.yaml): definitions, runs, and the plant and
controller of each run. Each scenario has a `kind` that names its measures (metrics.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from eha_controller import PidConfig, PositionController
from eha_controller.pid import CONTROLLER_NODE_KEYS
from eha_sim.experiments.closed_loop import Trajectory, run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.model.params import PLANT_MODELS, config_dir, load_params, read_section
from eha_sim.solvers import make_plant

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
    return PidConfig.from_dict(read_section(params_file, "eha_controller", CONTROLLER_NODE_KEYS,
                                            **overrides))


def build(scenario: Scenario, run: Run, params_file: Path | str | None = None):
    """(plant, controller) of one run."""
    params = load_params(params_file, **{**scenario.plant, **run.plant})
    plant = make_plant(run.model, params)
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
