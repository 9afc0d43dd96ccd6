"""Brushless DC motor with current protection (paper Sec. III-A, eq. 1 and Fig. 2)."""

from eha_sim.model._jit import jit
from eha_sim.model.params import P


@jit
def protected_voltage(u_cmd: float, omega: float, p) -> float:
    """Winding voltage after the supply limit and the software current protection of Fig. 2.

    The protection clamps the voltage to E +/- R I_max, so L di/dt <= R (I_max - i): the
    current can approach but never pass the limit.
    """
    u_max = p[P.U_MAX]
    u = min(max(u_cmd, -u_max), u_max)
    e = p[P.KC] * omega
    band = p[P.R] * p[P.I_MAX]
    u = min(max(u, e - band), e + band)
    return min(max(u, -u_max), u_max)


@jit
def protected_voltage_slope(u_cmd: float, omega: float, p) -> float:
    """d protected_voltage / d omega: K_c while the protection holds the voltage at
    E +/- R I_max inside the supply limit, else 0."""
    u_max = p[P.U_MAX]
    u = min(max(u_cmd, -u_max), u_max)
    e = p[P.KC] * omega
    band = p[P.R] * p[P.I_MAX]
    if e - band < u < e + band:
        return 0.0
    held = e - band if u <= e - band else e + band
    return p[P.KC] if -u_max < held < u_max else 0.0


@jit
def current_rate(u: float, i: float, omega: float, p) -> float:
    """di/dt from U = E + L di/dt + R i, E = K_c omega (eq. 1)."""
    return (u - p[P.KC] * omega - p[P.R] * i) / p[P.L]


@jit
def speed_rate(i: float, omega: float, load_torque: float, p) -> float:
    """d omega/dt from K_i i = J d omega/dt + k_fric omega + T_l (eq. 1)."""
    return (p[P.KI] * i - p[P.KFRIC] * omega - load_torque) / p[P.J]
