"""A tight-tolerance reference integration of the same model with scipy's Radau (order 5).

Slow; it exists to check the fast integrator of `EhaPlant` (tests and benchmark).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

import eha_sim.model.assembled as model
from eha_sim.errors import IntegrationError
from eha_sim.model.assembled import N_STATES
from eha_sim.model.jacobian import jacobian
from eha_sim.solvers.plant import ATOL, EhaPlant


class ReferencePlant(EhaPlant):
    """EhaPlant integrated by scipy Radau at rtol=1e-10 (absolute tolerances 1e-4 of ATOL)."""

    def __init__(self, params, initial=None, *, rtol: float = 1e-10, atol_scale: float = 1e-4):
        super().__init__(params, initial)
        self._ref_rtol = rtol
        self._ref_atol = ATOL * atol_scale

    def _advance(self, dt: float) -> None:
        p, table, u = self._p, self._table, self._u.copy()

        def f(_t: float, y: np.ndarray) -> np.ndarray:
            out = np.empty(N_STATES)
            model.rhs(y, u, p, table, out)
            return out

        def jac(_t: float, y: np.ndarray) -> np.ndarray:
            out = np.empty((N_STATES, N_STATES))
            jacobian(y, u, p, table, out)
            return out

        sol = solve_ivp(f, (0.0, dt), self._y, method="Radau", rtol=self._ref_rtol,
                        atol=self._ref_atol, first_step=min(self._h, dt), jac=jac)
        if not sol.success:
            raise IntegrationError(f"reference integration failed at t={self._t} s: {sol.message}")
        self._y[:] = sol.y[:, -1]
        self._h = max(float(np.diff(sol.t).max()), 1e-9)
