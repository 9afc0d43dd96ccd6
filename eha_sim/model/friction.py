"""Piston friction (Sec. III-E): viscous, Stribeck with sign (eq. 9), Stribeck with tanh (eq. 10)."""

import math

from eha_sim.model._jit import jit
from eha_sim.model.params import P

VISCOUS, STRIBECK_SIGN, STRIBECK_TANH = 0, 1, 2


@jit
def stribeck_magnitude(v: float, p) -> float:
    """F_c + (F_s - F_c) exp(-|v|/alpha) + K_vis |v|: the bracket of eqs. (9)-(10)."""
    av = abs(v)
    return p[P.FC] + (p[P.FS] - p[P.FC]) * math.exp(-av / p[P.ALPHA]) + p[P.KVIS] * av


@jit
def friction_force(v: float, applied: float, p) -> float:
    """Friction force opposing the piston velocity v (N).

    applied is the net force driving the piston without friction; it is used only by eq. (9),
    which with sign(v) is implemented the Karnopp way: inside |v| < stick_velocity the piston
    sticks while |applied| <= F_s (friction balances it) and breaks away beyond.
    """
    model = int(p[P.FRIC_MODEL])
    if model == VISCOUS:
        return p[P.KVIS] * v
    if model == STRIBECK_TANH:
        return stribeck_magnitude(v, p) * math.tanh(v / p[P.BETA])
    if abs(v) >= p[P.V_STICK]:
        return stribeck_magnitude(v, p) * (1.0 if v > 0 else -1.0)
    return min(max(applied, -p[P.FS]), p[P.FS])


@jit
def friction_slopes(v: float, applied: float, p):
    """(d/dv, d/d applied) of friction_force."""
    model = int(p[P.FRIC_MODEL])
    if model == VISCOUS:
        return p[P.KVIS], 0.0
    av = abs(v)
    # d stribeck_magnitude / d|v|
    d_mag = p[P.KVIS] - (p[P.FS] - p[P.FC]) / p[P.ALPHA] * math.exp(-av / p[P.ALPHA])
    if model == STRIBECK_TANH:
        th = math.tanh(v / p[P.BETA])
        sign = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
        return sign * d_mag * th + stribeck_magnitude(v, p) * (1.0 - th * th) / p[P.BETA], 0.0
    if av >= p[P.V_STICK]:
        return d_mag, 0.0
    return 0.0, (1.0 if abs(applied) < p[P.FS] else 0.0)
