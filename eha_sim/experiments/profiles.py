"""Time profiles for setpoints and external loads: step, ramp, sine, off."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from eha_sim.errors import ScenarioError
from eha_sim.model.rules import check_keys

KINDS = ("off", "step", "ramp", "sine")


@dataclass(frozen=True)
class Profile:
    """A signal of time (s) in SI units.

    - off: `offset` at all times;
    - step: `offset` before `start`, `offset + value` from `start` on;
    - ramp: `offset`, then rising at `slope` per second from `start`, held at `offset + value`
      once reached if `value` is non-zero;
    - sine: `offset + amplitude sin(2 pi frequency (t - start))` from `start` on.

    Switch instants are compared with a tolerance of 1 ns, so a profile lands on the same
    control tick however the tick time was accumulated.
    """

    kind: str = "off"
    start: float = 0.0
    value: float = 0.0
    offset: float = 0.0
    slope: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ScenarioError(f"profile kind={self.kind!r}: must be one of {KINDS}")
        for key in ("start", "value", "offset", "slope", "amplitude", "frequency"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"profile {key}={v!r}: must be a finite number")
        if self.frequency < 0:
            raise ScenarioError(f"profile frequency={self.frequency!r}: must be >= 0 Hz")

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> Profile:
        values = dict(values or {})
        check_keys(values, cls.__dataclass_fields__, "profile", ScenarioError, required=False)
        return cls(**values)

    @classmethod
    def under(cls, values: dict[str, Any], prefix: str) -> Profile:
        """The profile under `prefix.` in a flat (ROS parameter) mapping."""
        cut = len(prefix) + 1
        return cls.from_dict({k[cut:]: v for k, v in values.items() if k.startswith(prefix + ".")})

    def __call__(self, t: float) -> float:
        if self.kind == "off" or t + 1e-9 < self.start:
            return self.offset
        if self.kind == "step":
            return self.offset + self.value
        if self.kind == "ramp":
            rise = self.slope * (t - self.start)
            if self.value:
                rise = min(rise, self.value) if self.value > 0 else max(rise, self.value)
            return self.offset + rise
        return self.offset + self.amplitude * math.sin(2 * math.pi * self.frequency * (t - self.start))


def profile_texts(prefix: str, unit: str) -> tuple[dict[str, str], dict[str, str]]:
    """(descriptions, rules) of the ROS parameters `prefix.<field>` of a profile in `unit`, as
    `ros2 param describe` shows them."""
    notes = {"kind": "the profile: off (offset at all times), step, ramp or sine",
             "start": "s: when the step, ramp or sine begins",
             "value": f"{unit}: the step's size; the ramp's end, offset + value (0: no end)",
             "offset": f"{unit}: the value before start, and what the ramp and sine start from",
             "slope": f"{unit}/s: the ramp's rate",
             "amplitude": f"{unit}: the sine's amplitude",
             "frequency": "Hz: the sine's frequency"}
    rules = {k: f"finite ({u})" for k, u in (("start", "s"), ("value", unit), ("offset", unit),
                                            ("slope", f"{unit}/s"), ("amplitude", unit))}
    rules.update(kind=f"one of {KINDS}", frequency=">= 0 Hz")
    return ({f"{prefix}.{k}": v for k, v in notes.items()},
            {f"{prefix}.{k}": v for k, v in rules.items()})
