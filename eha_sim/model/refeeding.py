"""Refeeding circuit: accumulator and two check valves (Sec. III-C, eqs. 4-5, Figs. 5-7)."""

from eha_sim.model._jit import jit
from eha_sim.model.params import P


@jit
def accumulator_pressure(v_oil: float, p) -> float:
    """Eq. (5): P_ac = P_aci V_gasi^k / (V_gasi - int Q_ac dt)^k, v_oil = int Q_ac dt."""
    v_gas = max(p[P.VGASI] - v_oil, 1e-3 * p[P.VGASI])
    return p[P.PACI] * (p[P.VGASI] / v_gas) ** p[P.KPOLY]


@jit
def low_pressure_side(v_oil: float, p) -> float:
    """Pressure the pump's case drains to: the accumulator's, or without the refeeding
    circuit a constant P_aci (the leaked oil, int Q_el dt, is still counted in v_oil)."""
    if p[P.REFEED] == 0.0:
        return p[P.PACI]
    return accumulator_pressure(v_oil, p)


@jit
def low_pressure_slope(v_oil: float, p) -> float:
    """d low_pressure_side / d v_oil: k P_ac / V_gas from eq. (5), 0 without the circuit."""
    v_gas = p[P.VGASI] - v_oil
    if p[P.REFEED] == 0.0 or v_gas <= 1e-3 * p[P.VGASI]:
        return 0.0
    return p[P.KPOLY] * accumulator_pressure(v_oil, p) / v_gas


@jit
def check_valve(dp: float, table):
    """(flow, d flow / d dp) of a valve's look-up table of Figs. 6 (rows: dp, flow): the flow
    from the accumulator into a line for dp = P_ac - P_line, held at the first breakpoint's
    (0: closed) at or below it, linear between breakpoints (the floats of np.interp) and held
    beyond the last."""
    xp, fp = table[0], table[1]
    last = xp.shape[0] - 1
    if dp <= xp[0] or (dp <= xp[1] and fp[0] == fp[1]):  # (a closed valve: the usual case)
        return fp[0], 0.0
    if dp >= xp[last]:
        return fp[last], 0.0
    j = 0
    while dp >= xp[j + 1]:
        j += 1
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (dp - xp[j]) + fp[j], slope


@jit
def check_valve_flow(dp: float, table) -> float:
    """The flow of `check_valve` alone."""
    return check_valve(dp, table)[0]


@jit
def relief_flow(pressure: float, p) -> float:
    """Flow of a line's relief valve to the accumulator (or case): K (P - P_relief) above it.
    Not in the paper; it bounds the pressure a stalled pump can build."""
    return p[P.K_RELIEF] * max(pressure - p[P.P_RELIEF], 0.0)


@jit
def relief_slope(pressure: float, p) -> float:
    """d relief_flow / d pressure."""
    return p[P.K_RELIEF] if pressure > p[P.P_RELIEF] else 0.0


@jit
def refeeding_flows(p1: float, p2: float, p_ac: float, q_el: float, p, table):
    """(Q_c1, Q_c2, Q_ac) of eq. (4), the check-valve flows counted net of the relief flows
    (into the lines); without the circuit the case drains at constant P_ac. `table[j]` is the
    valve of line j + 1 (the same table, unless a fault changed one: faults.py)."""
    q_r1, q_r2 = relief_flow(p1, p), relief_flow(p2, p)
    if p[P.REFEED] == 0.0:
        return -q_r1, -q_r2, q_el + q_r1 + q_r2
    q_c1 = check_valve_flow(p_ac - p1, table[0]) - q_r1
    q_c2 = check_valve_flow(p_ac - p2, table[1]) - q_r2
    return q_c1, q_c2, q_el - q_c1 - q_c2
