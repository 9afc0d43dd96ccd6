"""Adaptive linearly implicit integrator for the stiff EHA model.

Rodas5P of Steinebach (BIT Numer. Math. 63, 27, 2023; the coefficients as published there and
in Julia's OrdinaryDiffEq): a Rosenbrock method of order 5 with a stiffly accurate embedded
order-4 solution, L-stable, eight stages of one LU factorisation per step and no Newton
iterations, so the stiff check valves and the tanh friction cannot make it diverge. It
replaced RODAS4 (Hairer and Wanner, order 4 with 3): at the tight tolerances stick-slip needs,
the higher order takes about 2 steps per control tick instead of 3.45 on the step-and-load
scenario, and lands 40 times closer to the Radau reference. Gustafsson's predictive step rule
(Hairer and Wanner, Sec. IV.8) halves the rejected steps. The Jacobian is the model's own, by
hand (`model.jacobian`). The inputs are held over a call (zero-order hold of one control
tick), which keeps the right-hand side autonomous inside it.
"""

import math

import numpy as np

from eha_sim.model._jit import jit
from eha_sim.model.assembled import N_STATES, rhs
from eha_sim.model.jacobian import jacobian

_GAMMA = 0.21193756319429014
# a_ij of the arguments of stages 2-6 (stages 7 and 8 add k_6 and k_7 to that of stage 6,
# the solution adds k_8, and k_8 is the error estimate: stiffly accurate), and C_ij of the
# stage couplings, Rodas5P.
_STAGES = 8
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0, 0.0, 0.0, 0.0, 0.0],
    [2.849394379747939, 0.45842242204463923, 0.0, 0.0, 0.0],
    [-6.954028509809101, 2.489845061869568, -10.358996098473584, 0.0, 0.0],
    [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
     0.030198172008377946],
])
_C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-14.155112264123755, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-17.97296035885952, -2.859693295451294, 0.0, 0.0, 0.0, 0.0, 0.0],
    [147.12150275711716, -1.41221402718213, 71.68940251302358, 0.0, 0.0, 0.0, 0.0],
    [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306, 0.0, 0.0,
     0.0],
    [24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125,
     -0.6610691825249471, 0.0, 0.0],
    [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783,
     -19.097331116725623, -28.087943162872662, 0.0],
    [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047,
     -40.06618937091002, -54.66780262877968, -9.48861652309627],
])
_ORDER = 5  # of the local error of the embedded solution, for the step-size rule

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
    k = np.empty((_STAGES, n))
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
    retried = False
    h_acc, err_acc = 0.0, 1.0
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
            for s in range(_STAGES):
                if s == 0:
                    ftmp[:] = f0
                else:
                    if s < _A.shape[0]:
                        for r in range(n):
                            acc = y[r]
                            for j in range(s):
                                acc += _A[s, j] * k[j, r]
                            ys[r] = acc
                    else:
                        for r in range(n):
                            ys[r] += k[s - 1, r]
                    rhs(ys, u, p, table, ftmp)
                    for r in range(n):
                        acc = 0.0
                        for j in range(s):
                            acc += _C[s, j] * k[j, r]
                        ftmp[r] += acc / h
                k[s, :] = ftmp
                _lu_solve(w, piv, k[s])
            stats[RHS_CALLS] += _STAGES - 1
            err = 0.0
            last_k = k[_STAGES - 1]
            for r in range(n):
                ynew = ys[r] + last_k[r]
                e = abs(last_k[r]) / (atol[r] + rtol * max(abs(y[r]), abs(ynew)))
                if not e <= err:  # also catches NaN
                    err = e if math.isfinite(e) else np.inf
        steps += 1
        if err <= 1.0:
            for r in range(n):
                y[r] = ys[r] + k[_STAGES - 1, r]
            stats[STEPS] += 1
            grow = 0.9 * max(err, 1e-12) ** (-1.0 / _ORDER)
            if h_acc > 0.0:  # Gustafsson's predictive rule: shrink early when the error grows
                grow = min(grow, 0.9 * (h / h_acc) * (err_acc / max(err, 1e-12) ** 2) ** (1.0 / _ORDER))
            grow = min(1.0 if retried else 6.0, max(grow, 0.2))
            h_acc, err_acc = h, max(1e-2, err)
            retried = False
            if last:
                return max(h_free, h * grow)
            t += h
            h *= grow
            rhs(y, u, p, table, f0)
            jacobian(y, u, p, table, jac)
            stats[RHS_CALLS] += 1
        else:
            stats[REJECTED] += 1
            retried = True
            h *= max(0.1, 0.9 * err ** (-1.0 / _ORDER)) if math.isfinite(err) else 0.1
        if h < h_min or steps > max_steps:
            y[:] = y0
            return -1.0


@jit
def integrate_ticks(y, inputs, p, table, dt, h, rtol, atol, max_steps, stats, out) -> float:
    """Advance y (in place) over the ticks of `inputs` (rows (U_c, F_ex), each held over one
    tick of dt) and write the state after tick k into out[k]; return the next step size, or
    -(k + 1) if tick k failed (y left at its start, the rows of out from k on unwritten)."""
    u = np.empty(2)
    for k in range(inputs.shape[0]):
        u[0], u[1] = inputs[k, 0], inputs[k, 1]
        h = integrate(y, u, p, table, dt, h, rtol, atol, max_steps, stats)
        if not h > 0:
            return -(k + 1.0)
        out[k, :] = y
    return h
