"""Adaptive linearly implicit integrator for the stiff EHA model.

RODAS4 of Hairer and Wanner (Solving ODEs II, 2nd ed., Sec. IV.7): a Rosenbrock method of
order 4 with a stiffly accurate embedded order-3 solution, L-stable, one LU factorisation
and six right-hand sides per step and no Newton iterations, so the stiff check valves and
the tanh friction cannot make it diverge. The Jacobian is the model's own, by hand
(`model.jacobian`). The inputs
are held over a call (zero-order hold of one control tick), which keeps the right-hand side
autonomous inside it.
"""

import math

import numpy as np

from eha_sim.model._jit import jit
from eha_sim.model.assembled import N_STATES, rhs
from eha_sim.model.jacobian import jacobian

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
    """In-place LU with partial pivoting; False if singular. Zero multipliers are skipped:
    the model's Jacobian is sparse."""
    n = N_STATES  # a constant: the compiler unrolls the loops
    for k in range(n):
        m, big = k, abs(a[k, k])
        for r in range(k + 1, n):
            if abs(a[r, k]) > big:
                m, big = r, abs(a[r, k])
        piv[k] = m
        if big == 0.0:
            return False
        if m != k:
            for c in range(n):
                a[k, c], a[m, c] = a[m, c], a[k, c]
        inv = 1.0 / a[k, k]
        for r in range(k + 1, n):
            f = a[r, k]
            if f != 0.0:
                f *= inv
                a[r, k] = f
                for c in range(k + 1, n):
                    a[r, c] -= f * a[k, c]
    return True


@jit
def _lu_solve(lu, piv, b) -> None:
    """Solve in place with the factors of `_lu_factor`."""
    n = N_STATES
    for k in range(n):
        m = piv[k]
        b[k], b[m] = b[m], b[k]  # unconditionally: a branch costs more than a swap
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


@jit
def integrate(y, u, p, table, t_span, h, rtol, atol, max_steps, stats) -> float:
    """Advance y of `model.rhs` (in place) by t_span with inputs u held; return the next
    step size to try.

    Error control per component: |err_j| <= atol_j + rtol max(|y_j|, |y_new_j|). Returns a
    negative number (y unchanged) if the step size collapses, a non-finite value appears or
    max_steps is exceeded. stats[STEPS, REJECTED, RHS_CALLS] are incremented.
    """
    n = N_STATES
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
    jacobian(y, u, p, table, jac)
    stats[RHS_CALLS] += 1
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
            jacobian(y, u, p, table, jac)
            stats[RHS_CALLS] += 1
        else:
            stats[REJECTED] += 1
            h *= max(0.1, 0.9 * err**-0.25) if math.isfinite(err) else 0.1
        if h < h_min or steps > max_steps:
            y[:] = y0
            return -1.0
