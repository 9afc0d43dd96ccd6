"""The Jacobian d(dy/dt)/dy of the assembled model, by hand, term by term as `rhs` computes.

The integrator needs it once per step. Differentiating by hand costs about one right-hand
side where forward differences cost six, and it is exact: on a branch of a piecewise model
(the current protection, the check valves, the relief valves, the end stops, cavitation,
stiction) it is the slope of that branch. The unit tests hold it to central differences in
every regime.
"""

from eha_sim.model._jit import jit
from eha_sim.model.assembled import S
from eha_sim.model.friction import friction_slopes
from eha_sim.model.jack import (
    bulk_modulus_slope,
    chamber_volumes,
    effective_bulk_modulus,
    end_stop_force,
    end_stop_slopes,
    hydraulic_force,
)
from eha_sim.model.motor import protected_voltage_slope
from eha_sim.model.params import P
from eha_sim.model.pump import pump_flows
from eha_sim.model.refeeding import (
    check_valve,
    low_pressure_side,
    low_pressure_slope,
    refeeding_flows,
    relief_slope,
)


@jit
def jacobian(y, u, p, table, jac) -> None:
    """d rhs / dy at state y under inputs u into jac (rows: rates, columns: states)."""
    omega, x, v = y[S.SPEED], y[S.POSITION], y[S.VELOCITY]
    p1, p2 = y[S.P1], y[S.P2]
    p_ac = low_pressure_side(y[S.ACC_OIL], p)
    dpac = low_pressure_slope(y[S.ACC_OIL], p)
    jac[:, :] = 0.0
    # Motor (eq. 1, Fig. 2); the angle enters nothing, its column stays 0
    ind, inertia, disp = p[P.L], p[P.J], p[P.D]
    jac[S.CURRENT, S.CURRENT] = -p[P.R] / ind
    jac[S.CURRENT, S.SPEED] = (protected_voltage_slope(u[0], omega, p) - p[P.KC]) / ind
    jac[S.SPEED, S.CURRENT] = p[P.KI] / inertia
    jac[S.SPEED, S.SPEED] = -p[P.KFRIC] / inertia
    jac[S.SPEED, S.P1] = -disp / inertia
    jac[S.SPEED, S.P2] = disp / inertia
    jac[S.ANGLE, S.SPEED] = 1.0
    # Pump (eqs. 2-3) and refeeding (eqs. 4-5): the net flows n_1 into chamber 1 and n_2 out
    # of chamber 2 (before the volumes and the bulk modulus) and their slopes
    kip, kep, kij, area = p[P.KIP], p[P.KEP], p[P.KIJ], p[P.A]
    q1, q2, q_el = pump_flows(omega, p1, p2, p_ac, p)
    q_c1, q_c2, _ = refeeding_flows(p1, p2, p_ac, q_el, p, table)
    cv1 = cv2 = 0.0  # check-valve slopes by P_ac - P_line
    if p[P.REFEED] != 0.0:
        cv1 = check_valve(p_ac - p1, table[0])[1]
        cv2 = check_valve(p_ac - p2, table[1])[1]
    rv1, rv2 = relief_slope(p1, p), relief_slope(p2, p)
    leak = kij * (p1 - p2)
    n1 = q1 + q_c1 - area * v - leak
    n2 = area * v + leak - (q2 - q_c2)
    jac[S.ACC_OIL, S.P1] = kep + cv1 + rv1
    jac[S.ACC_OIL, S.P2] = kep + cv2 + rv2
    jac[S.ACC_OIL, S.ACC_OIL] = -(2.0 * kep + cv1 + cv2) * dpac
    # Chambers (eqs. 6-7)
    v1, v2 = chamber_volumes(x, p)
    g1, g2 = effective_bulk_modulus(p1, p) / v1, effective_bulk_modulus(p2, p) / v2
    jac[S.P1, S.SPEED] = g1 * disp
    jac[S.P1, S.POSITION] = -g1 * n1 * area / v1
    jac[S.P1, S.VELOCITY] = -g1 * area
    jac[S.P1, S.P1] = bulk_modulus_slope(p1, p) / v1 * n1 - g1 * (kip + kep + cv1 + rv1 + kij)
    jac[S.P1, S.P2] = g1 * (kip + kij)
    jac[S.P1, S.ACC_OIL] = g1 * (kep + cv1) * dpac
    jac[S.P2, S.SPEED] = -g2 * disp
    jac[S.P2, S.POSITION] = g2 * n2 * area / v2
    jac[S.P2, S.VELOCITY] = g2 * area
    jac[S.P2, S.P1] = g2 * (kij + kip)
    jac[S.P2, S.P2] = bulk_modulus_slope(p2, p) / v2 * n2 - g2 * (kij + kip + kep + cv2 + rv2)
    jac[S.P2, S.ACC_OIL] = g2 * (kep + cv2) * dpac
    # Piston (eq. 8) with the end stops and friction (eqs. 9-10)
    applied = hydraulic_force(p1, p2, p) - u[1] + end_stop_force(x, v, p)
    stop_x, stop_v = end_stop_slopes(x, v, p)
    fric_v, fric_applied = friction_slopes(v, applied, p)
    through = (1.0 - fric_applied) / p[P.M]  # of a change of the applied force
    jac[S.POSITION, S.VELOCITY] = 1.0
    jac[S.VELOCITY, S.POSITION] = through * stop_x
    jac[S.VELOCITY, S.VELOCITY] = through * stop_v - fric_v / p[P.M]
    jac[S.VELOCITY, S.P1] = through * area
    jac[S.VELOCITY, S.P2] = -through * area
