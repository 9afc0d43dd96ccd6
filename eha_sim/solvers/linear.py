"""The conventional linear model the paper compares against (Sec. IV-B, Figs. 15/16).

It is the nonlinear model linearised at rest with what transfer-function models leave out
removed: no refeeding circuit (the case drains at constant P_ac), viscous friction only, fixed
chamber volumes, no current protection, end stops or cavitation. It is found as the exact
Jacobian of `model.rhs` at that point (the model is bilinear there, so central differences are
exact), so no equation is written twice, and it is stepped exactly with the matrix exponential
(zero-order hold on the inputs). Pressures may go negative: that is the paper's point.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

import eha_sim.model.assembled as model
from eha_sim.errors import FaultError
from eha_sim.model.assembled import N_STATES
from eha_sim.model.params import EhaParams, pack
from eha_sim.solvers.plant import EhaPlant


def linearise(params: EhaParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, y0): dy/dt = A (y - y0) + B u about the rest state y0, u = (U_c, F_ex)."""
    lin = params.with_(refeeding=False, friction_model="viscous")
    p, table = pack(lin)
    y0 = model.initial_state(p)
    u0 = np.zeros(2)

    def f(y: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.empty(N_STATES)
        model.rhs(y, u, p, table, out)
        return out

    a = np.empty((N_STATES, N_STATES))
    for j, h in enumerate(np.maximum(np.abs(y0), 1.0) * 1e-6):
        e = np.zeros(N_STATES)
        e[j] = h
        a[:, j] = (f(y0 + e, u0) - f(y0 - e, u0)) / (2 * h)
    b = np.empty((N_STATES, 2))
    for j, h in enumerate((1e-3, 1.0)):
        e = np.zeros(2)
        e[j] = h
        b[:, j] = (f(y0, u0 + e) - f(y0, u0 - e)) / (2 * h)
    return a, b, y0


class LinearEhaPlant(EhaPlant):
    """Same interface as EhaPlant; stepped exactly as a linear time-invariant system."""

    def __init__(self, params: EhaParams, initial=None) -> None:
        super().__init__(params.with_(refeeding=False, friction_model="viscous"), initial)
        self._a, self._b, self._y0 = linearise(params)
        self._phi: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if dt not in self._phi:
            n = N_STATES
            m = np.zeros((n + 2, n + 2))
            m[:n, :n] = self._a
            m[:n, n:] = self._b
            e = expm(m * dt)
            self._phi[dt] = (e[:n, :n], e[:n, n:])
        return self._phi[dt]

    def _advance(self, dt: float) -> None:
        phi, gam = self._discrete(dt)
        self._y[:] = self._y0 + phi @ (self._y - self._y0) + gam @ self._u

    @property
    def conditions(self) -> frozenset[str]:
        return frozenset()

    @property
    def packed(self):
        raise FaultError("faults act on the nonlinear model; the linear one is fixed at its "
                         "operating point")
