"""The sensors between the plant's state and what a drive measures (docs/sensors.md).

Each measured signal (CHANNELS: piston position and velocity, motor angle and speed, the three
pressures, the winding current) passes through its own sensor, once per control tick:

  first-order lag (bandwidth) -> + offset, fault bias and drift -> + white noise
  -> range (saturation) -> quantisation (resolution) -> delay (whole ticks)
  -> a stuck sensor repeats what it gave on the fault's first tick; a dropped-out one
  gives None (no value).

A sensor with everything 0 is ideal: it passes the value through untouched, so the default
(all ideal) leaves the paper's results as they were. The noise comes from one generator per
sensor, seeded by (seed, actuator, channel): a run with noise is reproducible, and a sensor's
noise does not change when another sensor is switched on.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from eha_sim.errors import SensorError
from eha_sim.model.rules import Rule, check_keys, check_rules, integer, number

CHANNELS = ("position", "velocity", "motor_angle", "motor_speed", "p1", "p2", "p_acc", "current")
PISTON_CHANNELS = CHANNELS[:2]  # the piston's frame: without one of them the controller has nothing
UNITS = {"position": "m", "velocity": "m/s", "motor_angle": "rad", "motor_speed": "rad/s",
         "p1": "Pa", "p2": "Pa", "p_acc": "Pa", "current": "A"}
SEED_KEY = "sensor_seed"
SENSOR_KEYS = (SEED_KEY, *(f"{c}_sensor" for c in CHANNELS))  # in the eha_plant section

_FINITE = (number(math.isfinite), "a finite number")
SPEC_RULES: dict[str, Rule] = {
    "noise": (number(lambda x: x >= 0), ">= 0 (standard deviation, the signal's unit)"),
    "resolution": (number(lambda x: x >= 0), ">= 0 (quantisation step; 0 = none)"),
    "offset": _FINITE,
    "bandwidth": (number(lambda x: x >= 0), ">= 0 Hz (first-order lag; 0 = none)"),
    "delay": (integer(0), "an integer >= 0 (ticks)"),
    "low": _FINITE,
    "high": _FINITE,
}



@dataclass(frozen=True)
class SensorSpec:
    """One sensor, in the unit of its signal; `low` = `high` means no range (no saturation)."""

    noise: float = 0.0
    resolution: float = 0.0
    offset: float = 0.0
    bandwidth: float = 0.0  # Hz, -3 dB of the first-order lag
    delay: int = 0  # ticks
    low: float = 0.0
    high: float = 0.0

    def __post_init__(self) -> None:
        try:
            check_rules(self.__dict__, SPEC_RULES)
        except ValueError as exc:
            raise SensorError(str(exc)) from None
        if self.low > self.high:
            raise SensorError(f"low={self.low!r} > high={self.high!r}: the range is [low, high]")

    @property
    def ideal(self) -> bool:
        return self == SensorSpec()

    @classmethod
    def from_dict(cls, values: dict[str, Any], name: str = "sensor") -> SensorSpec:
        check_keys(values, [f.name for f in fields(cls)], name, SensorError, required=False)
        return cls(**{k: float(v) if k != "delay" and type(v) is int else v
                      for k, v in values.items()})


def sensor_specs(values: dict[str, Any]) -> tuple[dict[str, SensorSpec], int]:
    """The sensors (by channel) and the seed in a flat section (`position_sensor.noise`, ...)."""
    specs = {}
    for c in CHANNELS:
        prefix = f"{c}_sensor."
        specs[c] = SensorSpec.from_dict({k[len(prefix):]: v for k, v in values.items()
                                         if k.startswith(prefix)}, f"{c}_sensor")
    seed = values.get(SEED_KEY, 0)
    if type(seed) is not int or seed < 0:
        raise SensorError(f"{SEED_KEY}={seed!r}: must be an integer >= 0")
    return specs, seed


def rule_texts() -> dict[str, str]:
    """What each sensor key allows (for the ROS descriptors)."""
    texts = {SEED_KEY: "an integer >= 0"}
    for c in CHANNELS:
        texts.update({f"{c}_sensor.{k}": text if "(" in text else f"{text} ({UNITS[c]})"
                      for k, (_, text) in SPEC_RULES.items()})
    return texts


def true_values(state: Any) -> dict[str, float]:
    """The true values of CHANNELS in a plant state (eha_sim.solvers.PlantState)."""
    return {c: getattr(state, c) for c in CHANNELS}


class SensorFaults:
    """What is injected into one sensor now (faults.py sets it): a bias, a drift rate (from
    `drift_since`, s), stuck (at what it gave on the fault's first tick), dropped out, its
    noise times `noise_factor`."""

    def __init__(self) -> None:
        self.bias = 0.0
        self.drift = 0.0  # signal unit per s
        self.drift_since = 0.0
        self.stuck = False
        self.dropout = False
        self.noise_factor = 1.0

    @property
    def none(self) -> bool:
        return not (self.bias or self.drift or self.stuck or self.dropout) and self.noise_factor == 1.0


class Sensor:
    """One sensor's state: its lag, its delay line, its noise generator, its faults."""

    def __init__(self, spec: SensorSpec, dt: float, rng: np.random.Generator) -> None:
        self.spec, self.rng, self.faults = spec, rng, SensorFaults()
        self.gain = 1.0 - math.exp(-dt * 2 * math.pi * spec.bandwidth) if spec.bandwidth else 1.0
        self.lagged: float | None = None
        self.line: deque[float] = deque(maxlen=spec.delay + 1)
        self.held: float | None = None  # what a stuck sensor repeats

    def sample(self, x: float, t: float) -> float | None:
        s, f = self.spec, self.faults
        self.lagged = x if self.lagged is None else self.lagged + self.gain * (x - self.lagged)
        y = self.lagged + s.offset + f.bias + f.drift * max(t - f.drift_since, 0.0)
        if s.noise:
            y += s.noise * f.noise_factor * self.rng.standard_normal()
        if s.low < s.high:
            y = min(max(y, s.low), s.high)
        if s.resolution:
            y = s.resolution * round(y / s.resolution)
        self.line.append(y)
        y = self.line[0]  # `delay` ticks old (the first value until the line is full)
        if f.stuck:  # frozen at what it gave on the fault's first tick
            self.held = y if self.held is None else self.held
            y = self.held
        else:
            self.held = None
        return None if f.dropout else y


class Sensors:
    """The sensors of one actuator. `measure` takes the true values of CHANNELS at tick time t
    (s) and returns what is measured, None for a sensor that gives nothing this tick."""

    def __init__(self, specs: dict[str, SensorSpec] | None, dt: float, seed: int = 0,
                 actuator: int = 0) -> None:
        specs = specs or {}
        check_keys(specs, CHANNELS, "sensor channel", SensorError, required=False)
        self.sensors = {c: Sensor(specs.get(c, SensorSpec()), dt, np.random.default_rng(
            np.random.SeedSequence([seed, actuator, i]))) for i, c in enumerate(CHANNELS)}
        self.specs_ideal = all(s.spec.ideal for s in self.sensors.values())
        self.faulted = False  # a sensor fault is in effect (faults.py keeps it so)

    @property
    def ideal(self) -> bool:
        """Every sensor ideal and no sensor fault: the true values pass through (asked every
        tick: two flags)."""
        return self.specs_ideal and not self.faulted

    def describe(self) -> str:
        """The sensors that are not ideal, or 'ideal'."""
        return ",".join(c for c, s in self.sensors.items()
                        if not (s.spec.ideal and s.faults.none)) or "ideal"

    def measure(self, values: dict[str, float], t: float) -> dict[str, float | None]:
        if self.ideal:
            return dict(values)
        return {c: self.sensors[c].sample(values[c], t) for c in CHANNELS}
