"""The paper's scenarios (config/scenarios.yaml): definitions, runs, and the plant and
controller of each run. Each scenario has a `kind` that names its measures (metrics.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from eha_controller import PidConfig, PositionController
from eha_controller.pid import CONTROLLER_NODE_KEYS
from eha_sim.errors import ScenarioError
from eha_sim.experiments.closed_loop import Trajectory, run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.model.faults import Fault, FaultState, parse_faults
from eha_sim.model.params import PLANT_MODELS, config_dir, load_params, load_sensors, read_section
from eha_sim.model.sensors import SENSOR_KEYS, Sensors
from eha_sim.solvers import make_plant

KINDS = ("step_load", "pressure", "low_velocity", "tracking", "fault", "hold")
# what a kind's measures read of `metrics:`
KIND_METRICS = {"step_load": {"settle_band": "the settled band, a fraction of the step"},
                "pressure": {"ripple_window": "[start, end] s of the ripple",
                             "load_time": "s, the pressures' extremes from then on"},
                "low_velocity": {"ramp_speed": "the ramp's speed, m/s"},
                "fault": {"hold_window": "[start, end] s of the held load"},
                "hold": {"settle_time": "s, the peak-to-peak from then on",
                         "last": "s, the slips counted over the run's last seconds",
                         "slip_speed": "m/s, a slip: |v| rising through it"}}
SCENARIO_KEYS = ("kind", "duration", "control_period", "runs", "setpoint", "load", "figure",
                 "title", "controller", "plant", "metrics", "claims")
RUN_KEYS = ("model", "plant", "controller")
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
    """One entry of a scenarios file: `kind`, `duration`, `control_period` and `runs` are
    required; the paper's statements it checks are named under `claims` (metrics.CLAIMS)."""

    name: str
    kind: str
    duration: float
    control_period: float
    runs: tuple[Run, ...]
    setpoint: Profile = field(default_factory=Profile)
    load: Profile = field(default_factory=Profile)
    figure: str = ""
    title: str = ""
    controller: dict[str, Any] = field(default_factory=dict)
    plant: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    claims: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ScenarioError(f"scenario {self.name}: kind={self.kind!r} must be one of {KINDS}")
        for key in ("duration", "control_period"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ScenarioError(f"scenario {self.name}: {key}={value!r} must be a number > 0 s")
        if not self.runs:
            raise ScenarioError(f"scenario {self.name}: runs must name at least one run")
        for run in self.runs:
            if run.model not in PLANT_MODELS:
                raise ScenarioError(
                    f"scenario {self.name}, run {run.name}: model must be one of {PLANT_MODELS}")
        if self.kind == "fault" and sum(bool(run_faults(self, r)) for r in self.runs) != 1:
            raise ScenarioError(f"scenario {self.name}: a fault scenario has one run with plant.faults")
        for key, rule in KIND_METRICS.get(self.kind, {}).items():
            if key not in self.metrics:
                raise ScenarioError(
                    f"scenario {self.name}: a {self.kind} scenario needs metrics.{key} ({rule})")
        from eha_sim.experiments.metrics import check_claims  # the claims live beside the measures

        check_claims(self)


def load_scenarios(path: Path | str | None = None) -> dict[str, Scenario]:
    """All scenarios of a scenarios file (default: config/scenarios.yaml)."""
    path = Path(path or config_dir() / "scenarios.yaml")
    with path.open() as fh:
        doc = yaml.safe_load(fh)
    if not isinstance(doc, dict) or not doc:
        raise ScenarioError(f"{path}: must map scenario names to their entries")
    out = {}
    for name, spec in doc.items():
        try:
            out[name] = _scenario(str(name), spec)
        except ValueError as exc:
            raise ScenarioError(f"{path}: {exc}") from None
    return out


def _scenario(name: str, spec: Any) -> Scenario:
    """One entry of a scenarios file; ScenarioError naming the key and its rule."""
    if not isinstance(spec, dict):
        raise ScenarioError(f"scenario {name}: must be a mapping of {list(SCENARIO_KEYS)}")
    unknown = sorted(set(spec) - set(SCENARIO_KEYS))
    missing = [k for k in ("kind", "duration", "control_period", "runs") if k not in spec]
    if unknown or missing:
        raise ScenarioError(f"scenario {name}: " + "; ".join(
            [f"unknown key(s) {unknown}: the keys are {list(SCENARIO_KEYS)}"] * bool(unknown)
            + [f"missing key(s) {missing}"] * bool(missing)))
    spec = dict(spec)
    runs = spec.pop("runs")
    if not isinstance(runs, dict):
        raise ScenarioError(f"scenario {name}: runs must map run names to their overrides ({list(RUN_KEYS)})")
    for key in ("controller", "plant", "metrics"):
        if not isinstance(spec.get(key, {}), dict):
            raise ScenarioError(f"scenario {name}: {key} must be a mapping")
    claims = spec.pop("claims", None) or []
    if not (isinstance(claims, list) and all(isinstance(c, str) for c in claims)):
        raise ScenarioError(f"scenario {name}: claims must be a list of claim names")
    out = []
    for r, v in runs.items():
        v = v or {}
        if not isinstance(v, dict) or set(v) - set(RUN_KEYS) or not all(
                isinstance(v.get(k, {}), dict) for k in ("plant", "controller")):
            raise ScenarioError(f"scenario {name}, run {r}: must map some of {list(RUN_KEYS)} "
                                "(plant and controller: mappings)")
        out.append(Run(name=str(r), **v))
    try:
        setpoint = Profile.from_dict(spec.pop("setpoint", None))
        load = Profile.from_dict(spec.pop("load", None))
    except (TypeError, KeyError, ValueError) as exc:
        raise ScenarioError(f"scenario {name}: {exc}") from None
    return Scenario(name=name, runs=tuple(out), setpoint=setpoint, load=load, claims=tuple(claims),
                    **spec)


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
