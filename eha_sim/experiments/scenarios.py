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
from eha_sim.model.faults import Fault, FaultState, parse_faults
from eha_sim.model.params import PLANT_MODELS, config_dir, load_params, load_sensors, read_section
from eha_sim.model.sensors import SENSOR_KEYS, Sensors
from eha_sim.solvers import make_plant

KINDS = ("step_load", "pressure", "low_velocity", "tracking", "fault")
INSTRUMENT_KEYS = ("faults", *SENSOR_KEYS)  # plant keys of a run that are the node's, not the model's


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


def _plant_overrides(scenario: Scenario, run: Run) -> tuple[dict[str, Any], dict[str, Any]]:
    """A run's plant overrides: (the model's, the sensors' and faults' of the plant node)."""
    over = {**scenario.plant, **run.plant}
    instruments = {k: over.pop(k) for k in list(over) if k in INSTRUMENT_KEYS}
    return over, instruments


def run_faults(scenario: Scenario, run: Run) -> list[Fault]:
    """The faults a run injects (its plant overrides' `faults`)."""
    return parse_faults(_plant_overrides(scenario, run)[1].get("faults", []))


def build(scenario: Scenario, run: Run, params_file: Path | str | None = None):
    """(plant, controller) of one run."""
    params = load_params(params_file, **_plant_overrides(scenario, run)[0])
    plant = make_plant(run.model, params)
    config = controller_config({**scenario.controller, **run.controller}, params_file)
    return plant, PositionController(config)


def instruments(scenario: Scenario, run: Run, plant, params_file: Path | str | None = None
                ) -> tuple[Sensors | None, FaultState | None]:
    """The sensors (None: all ideal) and the injected faults (None: none) of one run on its
    plant, from the params file and the run's plant overrides (`faults`, `<signal>_sensor`)."""
    over = _plant_overrides(scenario, run)[1]
    over.pop("faults", None)
    faults = run_faults(scenario, run)
    specs, seed = load_sensors(params_file, **over)
    dt = scenario.control_period
    ideal = all(spec.ideal for spec in specs.values())
    sensors = None if ideal and not faults else Sensors(specs, dt, seed)
    return sensors, FaultState(*plant.packed, sensors, faults) if faults else None


def run_run(scenario: Scenario, run: Run, params_file: Path | str | None = None) -> Trajectory:
    """One run of a scenario, headless, with its sensors and faults."""
    plant, controller = build(scenario, run, params_file)
    sensors, faults = instruments(scenario, run, plant, params_file)
    return run_closed_loop(plant, controller, scenario.setpoint, scenario.load,
                           scenario.duration, scenario.control_period, sensors, faults)


def run_scenario(scenario: Scenario, params_file: Path | str | None = None) -> dict[str, Trajectory]:
    """Trajectories of all runs of a scenario, by run name."""
    return {run.name: run_run(scenario, run, params_file) for run in scenario.runs}
