"""Bi-directional fixed-displacement pump with internal and external leakage (Sec. III-B)."""

from eha_sim.model._jit import jit
from eha_sim.model.params import P


@jit
def pump_flows(omega: float, p1: float, p2: float, p_ac: float, p):
    """(Q_1, Q_2, Q_el): flow into line 1 (eq. 2), flow drawn from line 2 (eq. 3), and the
    external leakage of both ports to the case, Q_el = Q_el1 + Q_el2."""
    q_ideal = p[P.D] * omega
    q_internal = p[P.KIP] * (p1 - p2)
    q_el1 = p[P.KEP] * (p1 - p_ac)
    q_el2 = p[P.KEP] * (p2 - p_ac)
    return q_ideal - q_internal - q_el1, q_ideal - q_internal + q_el2, q_el1 + q_el2


@jit
def pump_torque(p1: float, p2: float, p) -> float:
    """Load torque of the pump on the motor shaft, T_l = D (P_1 - P_2)."""
    return p[P.D] * (p1 - p2)
