"""Symmetric hydraulic jack and piston (Sec. III-D, eqs. 6-8), with end stops and cavitation.

End stops and cavitation are not in the paper; a usable plant needs them: chamber volumes stay
positive at the stroke ends, and a chamber pressure cannot be pulled below vapour pressure.
"""

from eha_sim.model._jit import jit
from eha_sim.model.params import P


@jit
def chamber_volumes(x: float, p):
    """(V_1, V_2) = (V_10 + A x, V_20 - A x)."""
    return p[P.V10] + p[P.A] * x, p[P.V20] - p[P.A] * x


@jit
def effective_bulk_modulus(pressure: float, p) -> float:
    """B, falling linearly to 0 between the cavitation and the vapour pressure.

    Below `cavitation_pressure` gas and vapour come out of the oil and the chamber turns
    soft, so the pressure approaches the vapour pressure but cannot pass it.
    """
    p_vap, p_cav = p[P.P_VAP], p[P.P_CAV]
    if pressure >= p_cav:
        return p[P.B]
    return p[P.B] * max((pressure - p_vap) / (p_cav - p_vap), 1e-9)


@jit
def bulk_modulus_slope(pressure: float, p) -> float:
    """d effective_bulk_modulus / d pressure."""
    p_vap, p_cav = p[P.P_VAP], p[P.P_CAV]
    if pressure >= p_cav or (pressure - p_vap) / (p_cav - p_vap) <= 1e-9:
        return 0.0
    return p[P.B] / (p_cav - p_vap)


@jit
def pressure_rates(q1f: float, q2f: float, x: float, v: float, p1: float, p2: float, p):
    """(dP_1/dt, dP_2/dt) from eqs. (6) and (7); Q_2f is the flow out of chamber 2."""
    v1, v2 = chamber_volumes(x, p)
    q_leak = p[P.KIJ] * (p1 - p2)
    a = p[P.A]
    dp1 = effective_bulk_modulus(p1, p) / v1 * (q1f - a * v - q_leak)
    dp2 = effective_bulk_modulus(p2, p) / v2 * (a * v + q_leak - q2f)
    return dp1, dp2


@jit
def end_stop_force(x: float, v: float, p) -> float:
    """Contact force of the stroke-end stops (spring-damper that only pushes)."""
    x_max = p[P.X_MAX]
    if x > x_max:
        return min(0.0, -p[P.K_STOP] * (x - x_max) - p[P.C_STOP] * v)
    if x < -x_max:
        return max(0.0, -p[P.K_STOP] * (x + x_max) - p[P.C_STOP] * v)
    return 0.0


@jit
def end_stop_slopes(x: float, v: float, p):
    """(d/dx, d/dv) of end_stop_force."""
    x_max = p[P.X_MAX]
    if x > x_max and -p[P.K_STOP] * (x - x_max) - p[P.C_STOP] * v < 0.0:
        return -p[P.K_STOP], -p[P.C_STOP]
    if x < -x_max and -p[P.K_STOP] * (x + x_max) - p[P.C_STOP] * v > 0.0:
        return -p[P.K_STOP], -p[P.C_STOP]
    return 0.0, 0.0


@jit
def hydraulic_force(p1: float, p2: float, p) -> float:
    """A (P_1 - P_2), the left side of eq. (8)."""
    return p[P.A] * (p1 - p2)
