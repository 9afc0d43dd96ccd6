"""Discrete position controllers: a PID and the gain-variable PID of the paper (eq. 11).

Pure Python, no ROS: the controller node and the headless loop call the same `update`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from eha_sim.errors import GainError
from eha_sim.model.rules import JOINT_PREFIX, Rule, check_keys, check_rules, number

MODES = ("fixed", "gain_variable")
VELOCITY_SOURCES = ("state", "position")  # eq. (11)'s velocity: the state's, or from the position
# The keys of the eha_controller section that configure the node, not the control law: these
# with their rules, and the scripted setpoint (a profile under `setpoint.`).
CONTROLLER_NODE_RULES: dict[str, Rule] = {"rate": (number(lambda x: x > 0), "> 0 Hz"),
                                          "position_limit": (number(lambda x: x > 0), "> 0 m"),
                                          "joint_prefix": JOINT_PREFIX,
                                          "command_rate_limit": (number(lambda x: x >= 0), ">= 0 m/s"),
                                          "command_accel_limit": (number(lambda x: x >= 0), ">= 0 m/s^2")}
TERMS = frozenset("pid")
_GAIN = (number(lambda x: x >= 0), ">= 0")
# The control law's settings and their rules (the refusals and the ROS descriptors say these).
PID_RULES: dict[str, Rule] = {
    "mode": (lambda x: x in MODES, f"one of {MODES}"),
    "kp": _GAIN, "ki": _GAIN, "kd": _GAIN, "gain_k1": _GAIN,
    "derivative_filter_time": (number(lambda x: x >= 0), ">= 0 s"),
    "gain_t": (number(lambda x: x >= 0), ">= 0 s/m"),
    "output_limit": (number(lambda x: x > 0), "> 0 V"),
    "scaled_terms": (lambda x: isinstance(x, str) and bool(x) and set(x) <= TERMS,
                     "letters from 'pid'"),
    "velocity_source": (lambda x: x in VELOCITY_SOURCES, f"one of {VELOCITY_SOURCES}"),
    "hold_band": (number(lambda x: x >= 0), ">= 0 m (0 = off)"),
    "hold_push": (number(lambda x: x >= 0), ">= 0 V"),
    "hold_speed": (number(lambda x: x >= 0), ">= 0 m/s"),
    "hold_delay": (number(lambda x: x >= 0), ">= 0 s"),
}
STALL_S = 0.05  # s: a gap between measurements longer than this and than STALL_PERIODS
STALL_PERIODS = 5  # control periods is a stall (step_over)
SETPOINT = "setpoint"
CONTROLLER_NODE_KEYS = (*CONTROLLER_NODE_RULES, SETPOINT)



@dataclass(frozen=True)
class PidConfig:
    """Controller settings (SI: error in m, output in V).

    mode: `fixed` PID, or `gain_variable`, where the terms named in `scaled_terms` are
    multiplied by K_v = 1 + K_1 exp(-T |xdot|) (eq. 11, K_1 = gain_k1, T = gain_t), xdot the
    measured velocity (`velocity_source` state) or, as on a drive with a position sensor
    only, the D term's derivative of the measured position (`position`: a backward
    difference through the first-order filter of derivative_filter_time).

    Holding (hold_band > 0): once the setpoint has rested hold_delay, the gain-variable law
    keeps K_v = 1, and while the piston is within hold_band of it and slower than hold_speed
    the integral stands still and the P term is bounded to +/- hold_push, a voltage below
    the one that builds the static friction against the stuck piston: the loop never breaks
    the piston away into a slip, which with stiction travels further than the band
    (docs/model.md, "Holding a load").
    """

    mode: str
    kp: float  # V/m
    ki: float  # V/(m s)
    kd: float  # V s/m
    derivative_filter_time: float  # s, first-order filter on the derivative
    output_limit: float  # V, |u| <= output_limit
    gain_k1: float  # -, K_1 of eq. (11)
    gain_t: float  # s/m, T of eq. (11)
    scaled_terms: str  # letters of the terms K_v multiplies: any of "p", "i", "d"
    velocity_source: str  # the xdot of eq. (11): "state" or "position"
    hold_band: float  # m, the hold's band around a resting setpoint (0: no hold logic)
    hold_push: float  # V, the bound of the P term in the band at standstill
    hold_speed: float  # m/s, standstill: slower than this
    hold_delay: float  # s, a setpoint at rest this long is held

    def __post_init__(self) -> None:
        try:
            check_rules(self.__dict__, PID_RULES)
        except ValueError as exc:
            raise GainError(str(exc)) from None

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PidConfig:
        """Build from a key -> value mapping; unknown or missing keys are errors."""
        check_keys(values, cls.__dataclass_fields__, "controller", GainError)
        return cls(**values)


def gain_factor(velocity: float, k1: float, t: float) -> float:
    """K_v = 1 + K_1 exp(-T |xdot|), eq. (11): large near standstill, 1 at speed."""
    return 1.0 + k1 * math.exp(-t * abs(velocity))


class PositionController:
    """PID on position with output limit, anti-windup and a filtered derivative.

    - P and I act on the error; D acts on the measured position (no kick on setpoint steps),
      through a first-order filter (backward Euler) of time constant derivative_filter_time.
    - Anti-windup by clamping: the integral does not grow while the output is saturated in
      the direction the error pushes.
    - In `gain_variable` mode K_v (eq. 11) scales the chosen terms. Scaling the integral is
      done on its increments, so changing K_v never makes the output jump.
    - Holding a resting setpoint (PidConfig, hold_band): K_v = 1, and at standstill within the
      band the integral stands still and the P term is bounded to hold_push.
    """

    def __init__(self, config: PidConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._deriv = 0.0
        self._last_meas: float | None = None
        self._last_setpoint: float | None = None
        self._resting = 0.0  # s the setpoint has not changed
        self.kv = 1.0
        self.holding = False  # this tick: in the band at standstill of a resting setpoint

    def step_over(self, gap: float, period: float) -> float:
        """The step (s) the next update takes over `gap` s since the measurement last acted
        on (period: the control period): the gap itself over a dropped frame or a few; over
        a stall (more than STALL_S and STALL_PERIODS periods: a stopped controller or plant)
        one period, with the derivative started afresh, so the loop resumes without the
        integral taking the whole gap as one step, nor the derivative the distance moved
        meanwhile (bumpless)."""
        if gap <= max(STALL_S, STALL_PERIODS * period):
            return gap
        self._last_meas, self._deriv = None, 0.0
        return period

    def update(self, setpoint: float, position: float, velocity: float, dt: float) -> float:
        """Voltage command for this tick; dt in s (a non-positive dt holds the integral)."""
        cfg = self.config
        if self._last_meas is not None and dt > 0:
            raw = -(position - self._last_meas) / dt
            self._deriv = (cfg.derivative_filter_time * self._deriv + dt * raw) / (
                cfg.derivative_filter_time + dt)
        self._last_meas = position
        if cfg.velocity_source == "position":
            velocity = -self._deriv
        self._resting = self._resting + max(dt, 0.0) if setpoint == self._last_setpoint else 0.0
        self._last_setpoint = setpoint
        error = setpoint - position
        resting = cfg.hold_band > 0 and self._resting >= cfg.hold_delay
        self.holding = resting and abs(error) < cfg.hold_band and abs(velocity) < cfg.hold_speed
        kv = gain_factor(velocity, cfg.gain_k1, cfg.gain_t) if (
            cfg.mode == "gain_variable" and not resting) else 1.0
        self.kv = kv
        sp, si, sd = ((kv if t in cfg.scaled_terms else 1.0) for t in "pid")
        p_term = sp * cfg.kp * error
        if self.holding:
            p_term = min(max(p_term, -cfg.hold_push), cfg.hold_push)
        d_term = sd * cfg.kd * self._deriv
        if dt > 0 and not self.holding:
            candidate = self._integral + si * cfg.ki * error * dt
            u = p_term + candidate + d_term
            if abs(u) <= cfg.output_limit or (u > 0) != (error > 0):
                self._integral = candidate
        u = p_term + self._integral + d_term
        return min(max(u, -cfg.output_limit), cfg.output_limit)
