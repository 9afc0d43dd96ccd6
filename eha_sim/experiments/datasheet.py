"""The actuator's datasheet, measured on the nonlinear closed loop (plant + controller).

What an actuator is specified and accepted by (SAE ARP5879 and ARP1281 frame these tests):
- frequency response setpoint -> position by stepped sines at several amplitudes (a nonlinear
  actuator's response depends on it), with the harmonic distortion;
- dynamic stiffness -F_ex / x against frequency, setpoint held, at a stated force amplitude;
- no-load rate limit, stall force, threshold (the smallest step that moves the piston within a
  stated time, fixed and gain-variable PID) and positioning accuracy under a steady load;
- holding steady loads, per controller: whether the loop rests or hunts (a limit cycle).

Each measurement is one `Task`, independent of the others, so that the tool can run them in
parallel. The settings are a spec file (config/datasheet.yaml), each key with a rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from eha_controller import PidConfig, PositionController
from eha_sim.errors import DatasheetError
from eha_sim.experiments import linear_loop, sinestream
from eha_sim.experiments.closed_loop import Trajectory, run_closed_loop
from eha_sim.experiments.metrics import holding
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.params import (
    PLANT_NODE_RULES,
    EhaParams,
    config_dir,
    load_params,
    read_ros_file,
    read_section,
)
from eha_sim.model.rules import check_keys, check_rules, integer, number
from eha_sim.solvers import make_plant

SPEC_RULES = {
    "frequency_min": (number(lambda x: x > 0), "> 0 Hz"),
    "frequency_max": (number(lambda x: x > 0), "> 0 Hz"),
    "frequencies": (integer(2), "a whole number >= 2"),
    "amplitudes": (lambda x: isinstance(x, list) and len(x) > 0 and all(
        number(lambda a: a > 0)(a) for a in x), "a list of amplitudes > 0 m"),
    "force_amplitude": (number(lambda x: x > 0), "> 0 N"),
    "stiffness_frequency_min": (number(lambda x: x > 0), "> 0 Hz"),
    "settle_time": (number(lambda x: x >= 0), ">= 0 s"),
    "settle_periods": (integer(0), "a whole number >= 0"),
    "measure_time": (number(lambda x: x >= 0), ">= 0 s"),
    "measure_periods": (integer(1), "a whole number >= 1"),
    "rate_step": (number(lambda x: x > 0), "> 0 m"),
    "stall_ramp_time": (number(lambda x: x > 0), "> 0 s"),
    "stall_hold_time": (number(lambda x: x > 0), "> 0 s"),
    "stall_resolution": (number(lambda x: x > 0), "> 0 N"),
    "stall_yield": (number(lambda x: x > 0), "> 0 m"),
    "threshold_window": (number(lambda x: x > 0), "> 0 s"),
    "threshold_min": (number(lambda x: x > 0), "> 0 m"),
    "threshold_max": (number(lambda x: x > 0), "> 0 m"),
    "threshold_steps_per_decade": (integer(1), "a whole number >= 1"),
    "accuracy_load": (number(lambda x: True), "a force in N"),
    "accuracy_time": (number(lambda x: x > 1), "> 1 s"),
    "resonance_span": (number(lambda x: 0 < x < 1), "a fraction in (0, 1)"),
    "resolution": (number(lambda x: 0 < x < 1), "a fraction in (0, 1)"),
    "phase_step": (number(lambda x: 0 < x < 180), "in (0, 180) deg"),
    "hold_loads": (lambda x: isinstance(x, list) and all(number(math.isfinite)(a) for a in x),
                   "a list of forces in N"),
    "hold_time": (number(lambda x: x > 0), "> 0 s"),
    "hold_settle_time": (number(lambda x: x >= 0), ">= 0 s"),
    "hold_last": (number(lambda x: x > 0), "> 0 s"),
    "hold_slip_speed": (number(lambda x: x > 0), "> 0 m/s"),
}


@dataclass(frozen=True)
class Spec:
    """What the datasheet measures and how (config/datasheet.yaml says what each key means)."""

    frequency_min: float
    frequency_max: float
    frequencies: int
    amplitudes: list
    force_amplitude: float
    stiffness_frequency_min: float
    settle_time: float
    settle_periods: int
    measure_time: float
    measure_periods: int
    rate_step: float
    stall_ramp_time: float
    stall_hold_time: float
    stall_resolution: float
    stall_yield: float
    threshold_window: float
    threshold_min: float
    threshold_max: float
    threshold_steps_per_decade: int
    accuracy_load: float
    accuracy_time: float
    resonance_span: float
    resolution: float
    phase_step: float
    hold_loads: list
    hold_time: float
    hold_settle_time: float
    hold_last: float
    hold_slip_speed: float

    @classmethod
    def load(cls, path: Path | str | None = None, **overrides: Any) -> Spec:
        """The spec of a file (default: config/datasheet.yaml) with overrides; DatasheetError
        naming an unknown key or a value against its rule."""
        path = Path(path or config_dir() / "datasheet.yaml")
        values = read_ros_file(path)
        check_keys(overrides, SPEC_RULES, "datasheet", DatasheetError, required=False)
        values.update(overrides)
        check_keys(values, SPEC_RULES, f"datasheet ({path})", DatasheetError)
        check_rules(values, SPEC_RULES, DatasheetError)
        return cls(**values)

    def check(self, act: Actuator) -> None:
        """What depends on the actuator: the amplitudes within the stroke, the frequencies
        below half the control rate."""
        half = act.params.stroke / 2
        nyquist = 0.5 / act.dt
        for key in ("frequency_min", "stiffness_frequency_min"):
            if getattr(self, key) >= self.frequency_max:
                raise DatasheetError(f"{key}={getattr(self, key)!r}: must be below frequency_max")
        if self.frequency_max >= nyquist:
            raise DatasheetError(f"frequency_max={self.frequency_max!r}: must be below half the "
                                 f"control rate ({nyquist:g} Hz)")
        for key, value in (("amplitudes", max(self.amplitudes)), ("rate_step", self.rate_step),
                           ("threshold_max", self.threshold_max)):
            if value >= half:
                raise DatasheetError(f"{key}: {value!r} m is beyond the stroke (+/- {half:g} m)")
        if self.threshold_min >= self.threshold_max:
            raise DatasheetError("threshold_min must be below threshold_max")
        if not self.hold_settle_time < self.hold_time or not self.hold_last <= self.hold_time:
            raise DatasheetError("hold_settle_time and hold_last must lie within hold_time")

    def grid(self, low: float) -> list[float]:
        """Log-spaced frequencies from `low` to frequency_max (any frequency: each is measured
        over whole periods of its own sine)."""
        return [float(f) for f in np.geomspace(low, self.frequency_max, self.frequencies)]

    def around(self, centre: float) -> list[float]:
        """Frequencies within +/- resonance_span of `centre`, `resolution` apart (fractions
        of it): where the stiffness dips, both models are measured at these."""
        k = round(self.resonance_span / self.resolution)
        return [centre * (1 + i * self.resolution) for i in range(-k, k + 1)]


@dataclass(frozen=True)
class Actuator:
    """The closed loop measured: plant parameters and controller, at the control period dt
    (the plant's tick, 1 / its `rate`)."""

    params: EhaParams
    controller: PidConfig
    dt: float
    model: str = "nonlinear"  # or "linear": the conventional model through the same tests

    @classmethod
    def of(cls, params_file=None, mode: str | None = None) -> Actuator:
        """The plant, the controller and the rate of a params file (default: config/eha.yaml)."""
        cfg = controller_config({"mode": mode} if mode else {}, params_file)
        rate = {"rate": read_section(params_file, "eha_plant").get("rate")}
        check_rules(rate, {"rate": PLANT_NODE_RULES["rate"]})
        return cls(load_params(params_file), cfg, 1.0 / rate["rate"])

    def run(self, setpoint: Profile, load: Profile, duration: float,
            mode: str | None = None) -> Trajectory:
        cfg = replace(self.controller, mode=mode) if mode else self.controller
        return run_closed_loop(make_plant(self.model, self.params), PositionController(cfg),
                               setpoint, load, duration, self.dt)


# A fundamental of the position below this is no motion: the piston stays stuck in its
# friction and only creeps (its gain is kept, its phase says nothing)
MOTION_FLOOR = 1e-7  # m
LOAD_START = 0.1  # s: a steady load (accuracy, holds) is applied then, the setpoint held


# --- one measurement each ------------------------------------------------------------


def sine_point(act: Actuator, spec: Spec, response: str, amplitude: float,
               frequency: float) -> dict:
    """One stepped-sine point: `response` "position" (a setpoint sine of `amplitude` m) or
    "stiffness" (an external force sine of `amplitude` N), measured on whole periods after
    the transient. Gain in m/m or N/m, phase in degrees."""
    period = 1.0 / frequency
    periods = max(spec.measure_periods, math.ceil(spec.measure_time / period - 1e-9))
    settle = max(spec.settle_periods * period, spec.settle_time)
    sine = Profile(kind="sine", amplitude=amplitude, frequency=frequency)
    held = Profile()
    tr = act.run(sine, held, settle + periods * period) if response == "position" else \
        act.run(held, sine, settle + periods * period)
    n = sinestream.period_samples(frequency, act.dt, periods)
    window = slice(len(tr["t"]) - 1 - n, len(tr["t"]) - 1)  # whole periods, the last sample out
    u = tr["setpoint" if response == "position" else "force"][window]
    h, thd = sinestream.response(tr["t"][window], u, tr["position"][window], frequency)
    motion = abs(h) * amplitude  # the position's fundamental, m
    if response == "stiffness":
        h = -1.0 / h
    return {"test": response, "amplitude": amplitude, "frequency_hz": frequency,
            "gain": abs(h), "gain_db": float(sinestream.db(h)),
            "phase_deg": math.degrees(math.atan2(h.imag, h.real)), "distortion": thd,
            "peak_velocity_mps": float(np.abs(tr["velocity"][window]).max()),
            "moved": bool(motion >= MOTION_FLOOR)}


def rate_limit(act: Actuator, spec: Spec) -> dict:
    """No-load rate limit: the largest piston velocity of a step of rate_step out and back."""
    d = spec.rate_step
    duration = 0.5 + d / 0.05  # room for any rate above 50 mm/s
    tr = act.run(Profile(kind="step", value=d), Profile(), duration)
    back = act.run(Profile(kind="step", value=-d), Profile(), duration)
    return {"test": "rate_limit", "extend_mps": float(tr["velocity"].max()),
            "retract_mps": float(-back["velocity"].min()),
            "rate_limit_mps": float(min(tr["velocity"].max(), -back["velocity"].min()))}


def holds(act: Actuator, spec: Spec, force: float) -> bool:
    """Whether the actuator holds `force` (N, opposing +x) with its setpoint at mid-stroke:
    ramped up over stall_ramp_time, then held for stall_hold_time, the piston never yielding
    stall_yield."""
    ramp = Profile(kind="ramp", slope=force / spec.stall_ramp_time, value=force)
    tr = act.run(Profile(), ramp, spec.stall_ramp_time + spec.stall_hold_time)
    return bool(tr["position"].min() > -spec.stall_yield)


def stall_force(act: Actuator, spec: Spec) -> dict:
    """Stall force: the largest force held, by bisection to stall_resolution between 0 and
    twice what the current limit and the relief valves allow. Each level is ramped up and then
    held, not ramped through: beyond the motor's torque the load back-drives the pump and its
    rotor (some 30 t of inertia seen at the piston), so a ramp would be read late."""
    expected = expected_stall_force(act.params)
    lo, hi = 0.0, 2.0 * expected
    if holds(act, spec, hi):
        return {"test": "stall_force", "stall_force_n": math.inf, "expected_n": expected}
    while hi - lo > spec.stall_resolution:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(act, spec, mid) else (lo, mid)
    return {"test": "stall_force", "stall_force_n": lo, "expected_n": expected}


def expected_stall_force(params: EhaParams) -> float:
    """What the current limit and the relief valves allow: A min(K_i I_max / D, P_relief -
    P_ac0), the loaded line at the smaller of the two pressures, the other at the
    accumulator's precharge."""
    torque_limited = params.torque_constant * params.current_limit / params.pump_displacement
    relief_limited = params.relief_pressure - params.accumulator_initial_pressure
    return params.piston_area * min(torque_limited, relief_limited)


def moves(act: Actuator, spec: Spec, step: float, mode: str) -> bool:
    """Whether a step of `step` m from rest moves the piston half of it within the window."""
    tr = act.run(Profile(kind="step", value=step), Profile(), spec.threshold_window, mode=mode)
    return bool(tr["position"].max() >= 0.5 * step)


def threshold(act: Actuator, spec: Spec, mode: str) -> dict:
    """Threshold: the smallest step command that moves the piston half of it within
    threshold_window, and from which on every larger step does (the steps of a log grid
    from threshold_min to threshold_max). Stick-slip makes "moves" not monotonic in the step,
    so the grid is scanned, not bisected; below the threshold the piston only creeps (the
    tanh friction of eq. (10) is a steep damper, F_s / beta, at standstill)."""
    decades = math.log10(spec.threshold_max / spec.threshold_min)
    grid = np.geomspace(spec.threshold_min, spec.threshold_max,
                        max(2, round(decades * spec.threshold_steps_per_decade) + 1))
    value = math.inf
    for step in grid[::-1]:
        if not moves(act, spec, float(step), mode):
            break
        value = float(step)
    return {"test": "threshold", "mode": mode, "threshold_m": value,
            "window_s": spec.threshold_window}


def accuracy(act: Actuator, spec: Spec) -> dict:
    """Positioning accuracy under a steady load: setpoint held, accuracy_load applied at
    0.1 s; the error of the last second of accuracy_time (mean and largest)."""
    tr = act.run(Profile(), Profile(kind="step", start=LOAD_START, value=spec.accuracy_load),
                 spec.accuracy_time)
    last = tr.window(spec.accuracy_time - 1.0, spec.accuracy_time)
    err = tr["setpoint"][last] - tr["position"][last]
    return {"test": "accuracy", "load_n": spec.accuracy_load,
            "mean_error_m": float(err.mean()), "max_error_m": float(np.abs(err).max())}


def hold(act: Actuator, spec: Spec, mode: str, load: float) -> dict:
    """Holding a steady load: setpoint 0, `load` from 0.1 s, hold_time long; whether the loop
    then rests or hunts (metrics.holding: peak-to-peak from hold_settle_time on, the slips of
    the last hold_last seconds)."""
    load_step = Profile(kind="step", start=LOAD_START, value=load)
    tr = act.run(Profile(), load_step, spec.hold_time, mode=mode)
    return {"test": "hold", "mode": mode, "load_n": load,
            **holding(tr, LOAD_START, spec.hold_settle_time, spec.hold_time - spec.hold_last,
                      spec.hold_slip_speed)}


# --- the whole datasheet as tasks ------------------------------------------------------

MEASUREMENTS = {"sine": sine_point, "rate_limit": rate_limit, "stall_force": stall_force,
                "threshold": threshold, "accuracy": accuracy, "hold": hold}


@dataclass(frozen=True)
class Task:
    """One measurement: MEASUREMENTS[name](actuator, spec, *args)."""

    name: str
    args: tuple = ()

    def __call__(self, act: Actuator, spec: Spec) -> dict:
        return MEASUREMENTS[self.name](act, spec, *self.args)


def tasks(spec: Spec, act: Actuator) -> list[Task]:
    """Every measurement of the datasheet, the longest first (they finish together). The
    stiffness is measured on the log grid and densely around the linear model's resonance
    (linear_loop.resonance), so that both models are compared where it dips."""
    modes = ("fixed", "gain_variable")
    out = [Task("hold", (m, f)) for m in modes for f in spec.hold_loads]
    out += [Task("threshold", (m,)) for m in modes]
    out += [Task("stall_force"), Task("accuracy"), Task("rate_limit")]
    centre = linear_loop.resonance(act.params, act.controller, act.dt)["frequency_hz"]
    stiffness = sorted({*spec.grid(spec.stiffness_frequency_min),
                        *(f for f in spec.around(centre) if f < spec.frequency_max)})
    sines = [Task("sine", ("stiffness", spec.force_amplitude, f)) for f in stiffness]
    sines += [Task("sine", ("position", a, f)) for a in spec.amplitudes
              for f in spec.grid(spec.frequency_min)]
    return out + sorted(sines, key=lambda t: t.args[2])


def _position_points(rows: list[dict], amplitude: float) -> list[dict]:
    return sorted((r for r in rows if r["test"] == "position" and r["amplitude"] == amplitude),
                  key=lambda r: r["frequency_hz"])


def phase_90(rows: list[dict], amplitude: float, phase_step: float) -> dict:
    """sinestream.phase_crossing of -90 deg over the points of an amplitude that moved (the
    phase of a point without motion says nothing)."""
    moved = [r for r in _position_points(rows, amplitude) if r["moved"]]
    return sinestream.phase_crossing(np.array([r["frequency_hz"] for r in moved]),
                                     sinestream.unwrapped_deg([r["phase_deg"] for r in moved]),
                                     -90.0, phase_step)


def refinements(spec: Spec, rows: list[dict]) -> list[Task]:
    """Sines that narrow each amplitude's -90 deg bracket where its phase jumps (one between
    the two points, in log f) while the bracket is wider than `resolution`."""
    out = []
    for amp in spec.amplitudes:
        jump = phase_90(rows, amp, spec.phase_step).get("jump")
        if jump and jump[1] / jump[0] > 1 + spec.resolution:
            out.append(Task("sine", ("position", amp, math.sqrt(jump[0] * jump[1]))))
    return out


def summary(rows: list[dict], phase_step: float) -> dict:
    """Per amplitude: bandwidth at -3 dB, frequency at -90 degrees (or the jump across it),
    resonance peak; the stiffness minimum; the holds; and the limits, from the rows."""
    out: dict[str, Any] = {"position": {}, "stiffness": {}, "hold": {}}
    for amp in sorted({r["amplitude"] for r in rows if r["test"] == "position"}):
        pts = _position_points(rows, amp)
        f = np.array([r["frequency_hz"] for r in pts])
        g = np.array([r["gain_db"] for r in pts])
        peak = int(np.argmax(g))
        cross = phase_90(rows, amp, phase_step)
        out["position"][amp] = {"bandwidth_3db_hz": sinestream.crossing(f, g, -3.0),
                                "phase_90_hz": cross["hz"], "phase_90_jump": cross.get("jump"),
                                "peak_db": float(g[peak]), "peak_hz": float(f[peak])}
    stiff = sorted((r for r in rows if r["test"] == "stiffness"), key=lambda r: r["frequency_hz"])
    if stiff:
        low = min(stiff, key=lambda r: r["gain"])
        out["stiffness"] = {"amplitude_n": stiff[0]["amplitude"],
                            "lowest_hz": stiff[0]["frequency_hz"], "at_lowest_npm": stiff[0]["gain"],
                            "minimum_npm": low["gain"], "minimum_hz": low["frequency_hz"]}
    for r in sorted((r for r in rows if r["test"] == "hold"), key=lambda r: r["load_n"]):
        out["hold"].setdefault(r["mode"], []).append({k: v for k, v in r.items()
                                                      if k not in ("test", "mode")})
    for r in rows:
        if r["test"] == "threshold":
            out[f"threshold_{r['mode']}_m"] = r["threshold_m"]
        elif r["test"] in ("rate_limit", "stall_force", "accuracy"):
            out[r["test"]] = {k: v for k, v in r.items() if k != "test"}
    return out

