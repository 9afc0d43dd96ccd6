"""The assembled nonlinear model (Fig. 13): state vector, right-hand side and conditions.

State order (SI): current i, motor speed omega, motor angle theta, piston position x,
piston velocity xdot, chamber pressures P_1 and P_2, accumulator oil volume int Q_ac dt.
Inputs: winding voltage command U_c (V) and external force F_ex (N, opposing +x as in eq. 8).
"""

from enum import IntEnum

import numpy as np

from eha_sim.errors import ParameterError
from eha_sim.model._jit import jit
from eha_sim.model.friction import friction_force
from eha_sim.model.jack import end_stop_force, hydraulic_force, pressure_rates
from eha_sim.model.motor import current_rate, protected_voltage, speed_rate
from eha_sim.model.params import P
from eha_sim.model.pump import pump_flows, pump_torque
from eha_sim.model.refeeding import low_pressure_side, refeeding_flows


class StateIndex(IntEnum):
    """Index of each state in the state vector."""

    CURRENT = 0
    SPEED = 1
    ANGLE = 2
    POSITION = 3
    VELOCITY = 4
    P1 = 5
    P2 = 6
    ACC_OIL = 7


S = StateIndex  # the short name the compiled model uses
N_STATES = len(StateIndex)


@jit
def rhs(y, u, p, table, dydt) -> None:
    """dy/dt of the nonlinear model into dydt, for inputs u = (U_c, F_ex)."""
    i, omega, x, v = y[S.CURRENT], y[S.SPEED], y[S.POSITION], y[S.VELOCITY]
    p1, p2 = y[S.P1], y[S.P2]
    p_ac = low_pressure_side(y[S.ACC_OIL], p)
    # Motor (eq. 1, Fig. 2)
    volt = protected_voltage(u[0], omega, p)
    dydt[S.CURRENT] = current_rate(volt, i, omega, p)
    dydt[S.SPEED] = speed_rate(i, omega, pump_torque(p1, p2, p), p)
    dydt[S.ANGLE] = omega
    # Pump (eqs. 2-3) and refeeding circuit (eqs. 4-5)
    q1, q2, q_el = pump_flows(omega, p1, p2, p_ac, p)
    q_c1, q_c2, q_ac = refeeding_flows(p1, p2, p_ac, q_el, p, table)
    dydt[S.ACC_OIL] = q_ac
    # Jack (eqs. 6-7) and piston (eq. 8) with friction (eqs. 9-10)
    dydt[S.P1], dydt[S.P2] = pressure_rates(q1 + q_c1, q2 - q_c2, x, v, p1, p2, p)
    applied = hydraulic_force(p1, p2, p) - u[1] + end_stop_force(x, v, p)
    dydt[S.POSITION] = v
    dydt[S.VELOCITY] = (applied - friction_force(v, applied, p)) / p[P.M]


# Bits of the condition word returned by `conditions`.
CURRENT_LIMITED = 1
VOLTAGE_SATURATED = 2
END_STOP = 4
CAVITATION = 8
CHECK_VALVE_OPEN = 16
RELIEF_OPEN = 32


@jit
def conditions(y, u, p, table) -> int:
    """Bit set of the physical limits active at state y under inputs u (see the constants)."""
    flags = 0
    u_max = p[P.U_MAX]
    u_sat = min(max(u[0], -u_max), u_max)
    if u_sat != u[0]:
        flags |= VOLTAGE_SATURATED
    if protected_voltage(u[0], y[S.SPEED], p) != u_sat:
        flags |= CURRENT_LIMITED
    if abs(y[S.POSITION]) > p[P.X_MAX]:
        flags |= END_STOP
    if min(y[S.P1], y[S.P2]) < p[P.P_CAV]:
        flags |= CAVITATION
    p_ac = low_pressure_side(y[S.ACC_OIL], p)
    q_c1, q_c2, _ = refeeding_flows(y[S.P1], y[S.P2], p_ac, 0.0, p, table)
    if q_c1 > 0.0 or q_c2 > 0.0:
        flags |= CHECK_VALVE_OPEN
    if max(y[S.P1], y[S.P2]) > p[P.P_RELIEF]:
        flags |= RELIEF_OPEN
    return flags


def initial_state(p, position: float = 0.0) -> np.ndarray:
    """The paper's rest state: at rest, both chambers at the accumulator pressure, the piston
    at `position` inside the stroke (ValueError outside it: the end stops would fling it)."""
    half = p[P.X_MAX]  # packed as stroke / 2
    if not abs(position) <= half:
        raise ParameterError(f"initial_position={position!r}: must be within the stroke, "
                             f"-{half:g} to {half:g} m")
    y = np.zeros(N_STATES)
    y[S.POSITION] = position
    y[S.P1] = y[S.P2] = p[P.PACI]
    return y
