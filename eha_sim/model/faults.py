"""Injected faults: the failures health monitoring of an EHA must catch (docs/fault_injection.md).

A fault has a name, a size, a start (s of simulated time) and a ramp (s: 0 is a step at the
start; else its effect grows linearly from healthy to `size` over the ramp). Plant faults act
on the packed parameters and the check-valve tables the compiled model reads (`apply`), sensor
faults on the sensors' fault state (sensors.py). The healthy size of each is in FAULTS; the
ground truth of a run is the list of faults in force, never a measured signal.

Written as text (a ROS string-array parameter, a scenario), a fault is
`NAME size=X [start=T] [ramp=R] [end=E]`, e.g. `pump_internal_leakage size=3 start=1 ramp=2`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from eha_sim.errors import FaultError
from eha_sim.model.params import ParamIndex
from eha_sim.model.sensors import CHANNELS, Sensors

# Plant faults: (healthy size, what the size is, the packed parameters it multiplies).
_FACTOR = "a factor on its healthy value (1: healthy)"
PLANT_FAULTS: dict[str, tuple[float, str, tuple[int, ...]]] = {
    "pump_internal_leakage": (1.0, _FACTOR, (ParamIndex.KIP,)),
    "pump_external_leakage": (1.0, _FACTOR, (ParamIndex.KEP,)),
    "jack_internal_leakage": (1.0, _FACTOR, (ParamIndex.KIJ,)),
    # the winding's R x k; the drive's current protection keeps its firmware band R I_max of
    # the healthy winding (eq. 1, Fig. 2), so the current it allows falls to I_max / k
    "winding_resistance": (1.0, _FACTOR, (ParamIndex.R,)),
    # demagnetisation: one flux, so the back-EMF constant falls with the torque constant
    "torque_constant": (1.0, _FACTOR, (ParamIndex.KI, ParamIndex.KC)),
    "friction": (1.0, _FACTOR + " of the Coulomb and static friction", (ParamIndex.FC, ParamIndex.FS)),
    "accumulator_gas_loss": (0.0, "the fraction of the gas charge lost, in [0, 1)", (ParamIndex.PACI,)),
    "check_valve_1": (1.0, "a factor on line 1's valve flow (0: stuck closed)", ()),
    "check_valve_2": (1.0, "a factor on line 2's valve flow (0: stuck closed)", ()),
    "check_valve_1_open": (0.0, "the opening line 1's valve is stuck at, in [0, 1] (1: full)", ()),
    "check_valve_2_open": (0.0, "the opening line 2's valve is stuck at, in [0, 1] (1: full)", ()),
}
# Sensor faults, per measured signal: NAME = <signal>_<kind>.
SENSOR_FAULTS: dict[str, tuple[float, str]] = {
    "bias": (0.0, "an offset, the signal's unit"),
    "drift": (0.0, "a rate, the signal's unit per s from the start"),
    "stuck": (0.0, "1: stuck at the last value (0: healthy)"),
    "dropout": (0.0, "1: no value (0: healthy)"),
    "noise": (1.0, "a factor on the sensor's noise (1: healthy)"),
}
FAULTS: dict[str, tuple[float, str]] = {
    **{k: v[:2] for k, v in PLANT_FAULTS.items()},
    **{f"{c}_{kind}": v for c in CHANNELS for kind, v in SENSOR_FAULTS.items()}}



@dataclass(frozen=True)
class Fault:
    name: str
    size: float
    start: float = 0.0  # s
    ramp: float = 0.0  # s
    end: float = math.inf  # s: healthy again from here (an intermittent fault)
    start_by_default: bool = field(default=False, compare=False, repr=False)  # not given

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise FaultError(f"unknown fault {self.name!r}; known: {', '.join(PLANT_FAULTS)}, "
                             f"and SIGNAL_{{{','.join(SENSOR_FAULTS)}}} for SIGNAL in "
                             f"{', '.join(CHANNELS)}")
        for key in ("size", "start", "ramp", "end"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or (
                    math.isinf(v) and key != "end"):
                raise FaultError(f"fault {self.name}: {key}={v!r} must be a finite number")
        if self.start < 0 or self.ramp < 0:
            raise FaultError(f"fault {self.name}: start and ramp must be >= 0 s")
        if self.end <= self.start:
            raise FaultError(f"fault {self.name}: end={self.end!r} must be after start={self.start!r}")
        kind = self.name.rsplit("_", 1)[-1]
        if self.name == "accumulator_gas_loss" and not 0 <= self.size < 1:
            raise FaultError(f"fault {self.name}: size={self.size!r} must be in [0, 1)")
        elif self.name.endswith("_open") and not 0 <= self.size <= 1:
            raise FaultError(f"fault {self.name}: size={self.size!r} must be in [0, 1]")
        elif kind in ("stuck", "dropout") and self.size not in (0, 1):
            raise FaultError(f"fault {self.name}: size={self.size!r} must be 0 or 1")
        elif self.name in ("winding_resistance", "torque_constant") and not self.size > 0:
            raise FaultError(f"fault {self.name}: size={self.size!r} must be > 0 (a factor)")
        elif (self.name in PLANT_FAULTS or kind == "noise") and self.size < 0:
            raise FaultError(f"fault {self.name}: size={self.size!r} must be >= 0 (a factor)")

    @property
    def healthy(self) -> float:
        return FAULTS[self.name][0]

    def progress(self, t: float) -> float:
        """0 before the start and from the end, 1 from the end of the ramp on (t in s)."""
        if t + 1e-9 < self.start or t + 1e-9 >= self.end:
            return 0.0
        if t + 1e-9 >= self.start + self.ramp:  # a step, or the end of the ramp
            return 1.0
        return (t - self.start) / self.ramp

    def effect(self, t: float) -> float:
        """The size in effect at time t: healthy before the start, then along the ramp."""
        return self.healthy + (self.size - self.healthy) * self.progress(t)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Fault:
        unknown = sorted(set(values) - set(KEYS) - {"start_by_default"})
        if unknown:
            raise FaultError(f"fault {values.get('name', values)}: unknown key(s) {unknown}; a "
                             f"fault has {', '.join(KEYS)}")
        try:
            return cls(**values)
        except TypeError as exc:
            raise FaultError(f"fault {values}: {exc}; a fault has {', '.join(KEYS)}") from None

    @classmethod
    def parse(cls, text: str, default_start: float = 0.0) -> Fault:
        """`NAME size=X [start=T] [ramp=R] [end=E]`."""
        name, *rest = text.split() or [""]
        values: dict[str, Any] = {"name": name}
        for item in rest:
            key, sep, value = item.partition("=")
            try:
                values[key] = float(value) if sep else None
            except ValueError:
                raise FaultError(f"fault {text!r}: {item!r} is not key=number") from None
        if "size" not in values:
            raise FaultError(f"fault {text!r}: give its size (NAME size=X [start=T] [ramp=R])")
        if "start" not in values:
            values.update(start=default_start, start_by_default=True)
        return cls.from_dict(values)

    def text(self) -> str:
        end = f" end={self.end:g}" if math.isfinite(self.end) else ""
        return f"{self.name} size={self.size:g} start={self.start:g} ramp={self.ramp:g}{end}"


KEYS = tuple(f.name for f in fields(Fault) if f.compare)  # a fault's keys, as given


def parse_faults(items, default_start: float = 0.0) -> list[Fault]:
    """Faults from texts (their start, where not given: `default_start`; a blank one is none:
    `ros2 param set` cannot send an empty list) or mappings; FaultError for a bad one or a
    name given twice."""
    faults = [Fault.parse(i, default_start) if isinstance(i, str) else Fault.from_dict(dict(i))
              for i in items if not (isinstance(i, str) and not i.strip())]
    names = [f.name for f in faults]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise FaultError(f"fault(s) {twice} given twice; one entry per fault")
    return faults


class FaultState:
    """The faults injected into one actuator: writes their effect at time t into its packed
    parameters and check-valve tables (healthy copies kept) and into its sensors."""

    def __init__(self, p: np.ndarray, table: np.ndarray, sensors: Sensors | None,
                 faults: list[Fault] | None = None) -> None:
        self.p, self.table, self.sensors = p, table, sensors
        self.healthy_p, self.healthy_table = p.copy(), table.copy()
        self.faults: list[Fault] = []
        self._settled = True  # nothing ramps: apply() has nothing to do until the next change
        self._pending: list[Fault] | None = None  # set() hands a new list over to apply()
        self.set(faults or [])

    def check(self, faults: list[Fault]) -> None:
        """FaultError if these faults cannot act here."""
        if self.sensors is None and any(f.name not in PLANT_FAULTS for f in faults):
            raise FaultError("sensor faults need the plant's sensors")

    def set(self, faults: list[Fault]) -> None:
        """Replace the faults in force (those left out heal) from the next `apply` on (safe
        from another thread than the one that applies: a real-time plant's tick thread)."""
        self.check(faults)
        self._pending = list(faults)

    def apply(self, t: float) -> None:
        """Write the faults' effect at time t (s); cheap while nothing starts or ramps."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self.faults, self._settled = pending, False
        if self._settled:
            return
        p, table = self.p, self.table
        p[:] = self.healthy_p
        table[:] = self.healthy_table
        effects = {f.name: f.effect(t) for f in self.faults}
        for name, (_, _, targets) in PLANT_FAULTS.items():
            k = effects.get(name)
            if k is None or not targets:
                continue
            if name == "accumulator_gas_loss":
                p[ParamIndex.PACI] *= 1.0 - k
            else:
                for i in targets:
                    p[i] *= k
            if name == "winding_resistance":
                p[ParamIndex.I_MAX] /= k  # the protection's band R I_max is the healthy one
        for j in (0, 1):
            table[j, 1] *= effects.get(f"check_valve_{j + 1}", 1.0)
            opening = effects.get(f"check_valve_{j + 1}_open", 0.0)
            if opening > 0:  # held off its seat: a leak both ways beside the valve's own flow
                xp, fp = self.healthy_table[j]
                full = fp[-1] / xp[-1]  # the valve's conductance wide open (m^3/(s Pa))
                table[j, 1] += opening * full * xp
        if self.sensors is not None:
            for c, sensor in self.sensors.sensors.items():
                sf = sensor.faults
                sf.bias = effects.get(f"{c}_bias", 0.0)
                drift = next((f for f in self.faults if f.name == f"{c}_drift"), None)
                on = drift is not None and drift.progress(t) > 0
                sf.drift, sf.drift_since = (drift.size, drift.start) if on else (0.0, 0.0)
                sf.stuck = effects.get(f"{c}_stuck", 0.0) >= 1.0
                sf.dropout = effects.get(f"{c}_dropout", 0.0) >= 1.0
                sf.noise_factor = effects.get(f"{c}_noise", 1.0)
            self.sensors.faulted = not all(s.faults.none for s in self.sensors.sensors.values())
        self._settled = all(f.progress(t) == 1.0 and math.isinf(f.end) or t + 1e-9 >= f.end
                            for f in self.faults)

    def active(self, t: float) -> list[tuple[Fault, float]]:
        """The faults in effect at time t with their effect now (the ground truth)."""
        return [(f, f.effect(t)) for f in self.faults if f.progress(t) > 0]
