"""Closed-loop frequency responses of the conventional linear model, analytically.

The plant is the linear model of `solvers.linear` sampled exactly (zero-order hold) at the
control period; the controller is `PositionController`'s law written as a discrete state
space (integral, filtered derivative on the measurement, the last measurement). python-control
connects the two and evaluates the loop on the unit circle, so the responses are exact at the
sample instants, where the stepped sines measure the nonlinear model. The gain-variable law is
taken at standstill (K_v = 1 + K_1 on its scaled terms), its small-signal limit.
"""

from __future__ import annotations

import control
import numpy as np

from eha_controller import PidConfig
from eha_sim.model.assembled import StateIndex
from eha_sim.model.params import EhaParams
from eha_sim.solvers.linear import LinearEhaPlant


def controller_ss(cfg: PidConfig, dt: float) -> control.StateSpace:
    """u_k from (r_k, x_k); states (integral, filtered derivative, last measurement)."""
    kv = 1.0 + cfg.gain_k1 if cfg.mode == "gain_variable" else 1.0
    sp, si, sd = ((kv if t in cfg.scaled_terms else 1.0) for t in "pid")
    kp, ki, kd = sp * cfg.kp, si * cfg.ki * dt, sd * cfg.kd
    a = cfg.derivative_filter_time / (cfg.derivative_filter_time + dt)
    b = 1.0 / (cfg.derivative_filter_time + dt)
    return control.ss([[1, 0, 0], [0, a, b], [0, 0, 0]],
                      [[ki, -ki], [0, -b], [0, 1]],
                      [[1, kd * a, kd * b]],
                      [[kp + ki, -(kp + ki) - kd * b]], dt,
                      inputs=["r", "x"], outputs=["u"], name="pid")


def closed_loop(params: EhaParams, cfg: PidConfig, dt: float) -> control.StateSpace:
    """The sampled loop with inputs (setpoint r, external force F) and output position x."""
    phi, gamma = LinearEhaPlant(params)._discrete(dt)
    c = np.zeros((1, len(StateIndex)))
    c[0, StateIndex.POSITION] = 1.0
    plant = control.ss(phi, gamma, c, np.zeros((1, 2)), dt, inputs=["u", "F"], outputs=["x"],
                       name="plant")
    return control.interconnect([plant, controller_ss(cfg, dt)], inputs=["r", "F"],
                                outputs=["x"])


def responses(params: EhaParams, cfg: PidConfig, dt: float, freqs) -> dict[str, np.ndarray]:
    """Complex responses at `freqs` (Hz): setpoint -> position (m/m) and the dynamic
    stiffness -F_ex / x (N/m; F_ex opposes +x, so a stiff actuator has a positive real one)."""
    loop = closed_loop(params, cfg, dt)
    h = loop(np.exp(2j * np.pi * np.asarray(freqs, dtype=float) * dt))  # (1, 2, n)
    return {"position": h[0, 0], "stiffness": -1.0 / h[0, 1]}
