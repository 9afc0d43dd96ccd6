"""Closed-loop frequency responses of the conventional linear model, analytically.

The plant is the linear model of `solvers.linear` sampled exactly (zero-order hold) at the
control period; the controller is `PositionController`'s law written as a discrete state
space (integral, filtered derivative on the measurement, the last measurement). python-control
connects the two and evaluates the loop on the unit circle, so the responses are exact at the
sample instants, where the stepped sines measure the nonlinear model. The gain-variable law is
taken at standstill (K_v = 1 + K_1 on its scaled terms), its small-signal limit, or with
`at_speed` at K_v = 1. `margins` breaks the loop at the voltage for its robustness figures.
"""

from __future__ import annotations

import math
from dataclasses import replace

import control
import numpy as np

from eha_controller import PidConfig
from eha_controller.pid import MODES
from eha_sim.model.assembled import StateIndex
from eha_sim.model.params import EhaParams
from eha_sim.solvers.linear import LinearEhaPlant


def controller_ss(cfg: PidConfig, dt: float, at_speed: bool = False) -> control.StateSpace:
    """u_k from (r_k, x_k); states (integral, filtered derivative, last measurement)."""
    kv = 1.0 + cfg.gain_k1 if cfg.mode == "gain_variable" and not at_speed else 1.0
    sp, si, sd = ((kv if t in cfg.scaled_terms else 1.0) for t in "pid")
    kp, ki, kd = sp * cfg.kp, si * cfg.ki * dt, sd * cfg.kd
    a = cfg.derivative_filter_time / (cfg.derivative_filter_time + dt)
    b = 1.0 / (cfg.derivative_filter_time + dt)
    return control.ss([[1, 0, 0], [0, a, b], [0, 0, 0]],
                      [[ki, -ki], [0, -b], [0, 1]],
                      [[1, kd * a, kd * b]],
                      [[kp + ki, -(kp + ki) - kd * b]], dt,
                      inputs=["r", "x"], outputs=["u"], name="pid")


def plant_ss(params: EhaParams, dt: float) -> control.StateSpace:
    """The linear plant sampled with a zero-order hold: inputs (u, F), output x."""
    phi, gamma = LinearEhaPlant(params)._discrete(dt)
    c = np.zeros((1, len(StateIndex)))
    c[0, StateIndex.POSITION] = 1.0
    return control.ss(phi, gamma, c, np.zeros((1, 2)), dt, inputs=["u", "F"], outputs=["x"],
                      name="plant")


def closed_loop(params: EhaParams, cfg: PidConfig, dt: float,
                at_speed: bool = False) -> control.StateSpace:
    """The sampled loop with inputs (setpoint r, external force F) and output position x."""
    return control.interconnect([plant_ss(params, dt), controller_ss(cfg, dt, at_speed)],
                                inputs=["r", "F"], outputs=["x"])


def responses(params: EhaParams, cfg: PidConfig, dt: float, freqs) -> dict[str, np.ndarray]:
    """Complex responses at `freqs` (Hz): setpoint -> position (m/m) and the dynamic
    stiffness -F_ex / x (N/m; F_ex opposes +x, so a stiff actuator has a positive real one)."""
    loop = closed_loop(params, cfg, dt)
    h = loop(np.exp(2j * np.pi * np.asarray(freqs, dtype=float) * dt))  # (1, 2, n)
    return {"position": h[0, 0], "stiffness": -1.0 / h[0, 1]}


def margins(params: EhaParams, cfg: PidConfig, dt: float, at_speed: bool = False,
            points: int = 4000) -> dict[str, float]:
    """Robustness of the loop broken at the voltage, L = -K_x P_u (K_x: the controller from the
    measured position, P_u: the plant from the voltage), evaluated on a dense log grid up to
    half the control rate: the gain margin (1 / |L| where the phase crosses -180 deg with
    |L| < 1, the smallest), the phase margin (180 deg + the phase of L where |L| crosses 1,
    the smallest), the sensitivity peak max |1 / (1 + L)|, the first gain crossover and
    whether the closed loop is stable (every pole inside the unit circle)."""
    loop = -controller_ss(cfg, dt, at_speed)[0, 1] * plant_ss(params, dt)[0, 0]
    f = np.geomspace(1e-3, 0.5 / dt * (1 - 1e-6), points)
    h = np.asarray(loop(np.exp(2j * np.pi * f * dt))).ravel()
    mag, phase = np.abs(h), np.degrees(np.unwrap(np.angle(h)))
    gain_cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    pm = min(((phase[k] + 180.0) % 360.0 - 360.0 * ((phase[k] + 180.0) % 360.0 > 180.0)
              for k in gain_cross), default=math.inf)
    phase_cross = np.nonzero(np.diff(np.floor((phase + 180.0) / 360.0)))[0]
    gm = min((1.0 / mag[k] for k in phase_cross if mag[k] < 1.0), default=math.inf)
    stable = _stable(closed_loop(params, cfg, dt, at_speed))
    return {"gain_margin_db": float(20 * np.log10(gm)), "phase_margin_deg": float(pm),
            "sensitivity_peak": float(np.max(1.0 / np.abs(1.0 + h))),
            "crossover_hz": float(f[gain_cross[0]]) if len(gain_cross) else math.nan,
            "stable": stable}


def law_margins(params: EhaParams, cfg: PidConfig, dt: float) -> dict[str, dict[str, float]]:
    """`margins` of cfg's gains with each law: "fixed", and "gain_variable" at standstill."""
    return {mode: margins(params, replace(cfg, mode=mode), dt) for mode in MODES}


def _stable(sys: control.StateSpace) -> bool:
    """Every pole inside the unit circle, but for those at exactly 1: the states that only
    integrate and that nothing in the loop reads (the motor's angle, the accumulator's oil in
    the linear model)."""
    z = sys.poles()
    return bool(np.all((np.abs(z) < 1.0) | (np.abs(z - 1.0) < 1e-9)))


def resonance(params: EhaParams, cfg: PidConfig, dt: float) -> dict[str, float]:
    """The closed loop's least-damped oscillatory pole (the hydraulic resonance, the oil
    springs against the moving mass): its natural frequency |s| / 2 pi in Hz and damping
    ratio, s = ln(z) / dt of the sampled loop's pole z."""
    z = closed_loop(params, cfg, dt).poles().astype(complex)
    s = np.log(z[np.abs(z) > 0]) / dt
    s = s[s.imag > 1e-9]
    k = int(np.argmin(-s.real / np.abs(s)))
    return {"frequency_hz": float(abs(s[k]) / (2 * np.pi)),
            "damping_ratio": float(-s[k].real / abs(s[k]))}
