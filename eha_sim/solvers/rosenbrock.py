"""Adaptive linearly implicit integrator for the stiff EHA model.

RODAS4 of Hairer and Wanner (Solving ODEs II, 2nd ed., Sec. IV.7): a Rosenbrock method of
order 4 with a stiffly accurate embedded order-3 solution, L-stable, one LU factorisation
and six right-hand sides per step and no Newton iterations, so the stiff check valves and
the tanh friction cannot make it diverge. The Jacobian is found by forward differences in
groups of columns that share no row (six right-hand sides for the eight states). The inputs
are held over a call (zero-order hold of one control tick), which keeps the right-hand side
autonomous inside it.
"""

import math

import numpy as np

from eha_sim.model._jit import jit
from eha_sim.model.assembled import N_STATES, S, rhs

_GAMMA = 0.25
# Stage coefficients a_ij (stage arguments) and C_ij (stage couplings), RODAS4.
_A = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [1.544, 0.0, 0.0, 0.0],
    [0.9466785280815826, 0.2557011698983284, 0.0, 0.0],
    [3.314825187068521, 2.896124015972201, 0.9986419139977817, 0.0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950],
])
_C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [-5.6688, 0.0, 0.0, 0.0, 0.0],
    [-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0],
    [-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0.0, 0.0],
    [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0.0],
    [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
     -6.058818238834054],
])

# Meaning of stats[k] after `integrate`.
STEPS, REJECTED, RHS_CALLS = 0, 1, 2


@jit
def _lu_factor(a, piv) -> bool:
    """In-place LU with partial pivoting; False if singular."""
    n = a.shape[0]
    for k in range(n):
        m = k
        for r in range(k + 1, n):
            if abs(a[r, k]) > abs(a[m, k]):
                m = r
        piv[k] = m
        if a[m, k] == 0.0:
            return False
        if m != k:
            for c in range(n):
                a[k, c], a[m, c] = a[m, c], a[k, c]
        inv = 1.0 / a[k, k]
        for r in range(k + 1, n):
            a[r, k] *= inv
            f = a[r, k]
            for c in range(k + 1, n):
                a[r, c] -= f * a[k, c]
    return True


@jit
def _lu_solve(lu, piv, b) -> None:
    """Solve in place with the factors of `_lu_factor`."""
    n = lu.shape[0]
    for k in range(n):
        m = piv[k]
        if m != k:
            b[k], b[m] = b[m], b[k]
    for r in range(n):
        s = b[r]
        for c in range(r):
            s -= lu[r, c] * b[c]
        b[r] = s
    for r in range(n - 1, -1, -1):
        s = b[r]
        for c in range(r + 1, n):
            s -= lu[r, c] * b[c]
        b[r] = s / lu[r, r]


# Forward differences in groups of states whose columns share no row of the model's Jacobian
# (Curtis, Powell and Reid): one right-hand side per group. The current (rows di, domega) goes
# with the position (rows dv, dP1, dP2); the motor angle enters no equation (its column is 0).
# The entries are those of one column at a time, bit for bit: a row that does not read a
# state computes the same floats whether that state moved or not.
_GROUPS = ((S.CURRENT, S.POSITION), (S.SPEED,), (S.VELOCITY,), (S.P1,), (S.P2,), (S.ACC_OIL,))
_ROWS = {S.CURRENT: (S.CURRENT, S.SPEED),
         S.POSITION: (S.VELOCITY, S.P1, S.P2)}
_GROUP_OF = np.full(N_STATES, -1, dtype=np.int64)  # state -> its group (-1: column 0)
_OWNS = np.zeros((N_STATES, N_STATES), dtype=np.bool_)  # [state, row]: the row is its column's
for _g, _members in enumerate(_GROUPS):
    for _j in _members:
        _GROUP_OF[_j] = _g
        _OWNS[_j, list(_ROWS.get(_j, range(N_STATES)))] = True
JACOBIAN_RHS = len(_GROUPS)  # right-hand sides per Jacobian


@jit
def _jacobian(y, u, p, table, f0, scale, jac, ytmp, ftmp) -> None:
    n = y.shape[0]
    jac[:, :] = 0.0
    dy = np.empty(n)
    for g in range(JACOBIAN_RHS):
        ytmp[:] = y
        for j in range(n):
            if _GROUP_OF[j] == g:
                dy[j] = 1.5e-8 * max(abs(y[j]), scale[j])
                ytmp[j] = y[j] + dy[j]
        rhs(ytmp, u, p, table, ftmp)
        for j in range(n):
            if _GROUP_OF[j] == g:
                for r in range(n):
                    if _OWNS[j, r]:
                        jac[r, j] = (ftmp[r] - f0[r]) / dy[j]


@jit
def integrate(y, u, p, table, t_span, h, rtol, atol, max_steps, stats) -> float:
    """Advance y of `model.rhs` (in place) by t_span with inputs u held; return the next
    step size to try.

    Error control per component: |err_j| <= atol_j + rtol max(|y_j|, |y_new_j|). Returns a
    negative number (y unchanged) if the step size collapses, a non-finite value appears or
    max_steps is exceeded. stats[STEPS, REJECTED, RHS_CALLS] are incremented.
    """
    n = y.shape[0]
    y0 = y.copy()
    f0 = np.empty(n)
    k = np.empty((6, n))
    ys, ftmp = np.empty(n), np.empty(n)
    jac, w = np.empty((n, n)), np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    t = 0.0
    h = min(max(h, 1e-12), t_span)
    h_min = 1e-13 * max(t_span, 1e-3)
    rhs(y, u, p, table, f0)
    _jacobian(y, u, p, table, f0, atol, jac, ys, ftmp)
    stats[RHS_CALLS] += 1 + JACOBIAN_RHS
    steps = 0
    while True:
        h_free = h
        last = t + h >= t_span * (1.0 - 1e-12)
        if last:
            h = t_span - t
        fac = 1.0 / (h * _GAMMA)
        for r in range(n):
            for c in range(n):
                w[r, c] = -jac[r, c]
            w[r, r] += fac
        err = np.inf
        if _lu_factor(w, piv):
            for s in range(6):
                if s == 0:
                    ftmp[:] = f0
                else:
                    row = min(s, 4)  # the last stage is taken at y_5 + k_5
                    for r in range(n):
                        acc = y[r]
                        for j in range(row):
                            acc += _A[row, j] * k[j, r]
                        ys[r] = acc + k[4, r] if s == 5 else acc
                    rhs(ys, u, p, table, ftmp)
                    for r in range(n):
                        acc = 0.0
                        for j in range(s):
                            acc += _C[s, j] * k[j, r]
                        ftmp[r] += acc / h
                k[s, :] = ftmp
                _lu_solve(w, piv, k[s])
            stats[RHS_CALLS] += 5
            err = 0.0
            for r in range(n):
                ynew = ys[r] + k[5, r]
                e = abs(k[5, r]) / (atol[r] + rtol * max(abs(y[r]), abs(ynew)))
                if not e <= err:  # also catches NaN
                    err = e if math.isfinite(e) else np.inf
        steps += 1
        if err <= 1.0:
            for r in range(n):
                y[r] = ys[r] + k[5, r]
            stats[STEPS] += 1
            grow = min(6.0, 0.9 * max(err, 1e-12) ** -0.25)
            if last:
                return max(h_free, h * grow)
            t += h
            h *= grow
            rhs(y, u, p, table, f0)
            _jacobian(y, u, p, table, f0, atol, jac, ys, ftmp)
            stats[RHS_CALLS] += 1 + JACOBIAN_RHS
        else:
            stats[REJECTED] += 1
            h *= max(0.1, 0.9 * err**-0.25) if math.isfinite(err) else 0.1
        if h < h_min or steps > max_steps:
            y[:] = y0
            return -1.0
