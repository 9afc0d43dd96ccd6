"""Physics of the model: steady states with known answers, conservation, sub-model laws."""

import math

import numpy as np
import pytest

from eha_sim import EhaPlant
from eha_sim.model import assembled as m
from eha_sim.model.assembled import StateIndex
from eha_sim.model.friction import friction_force
from eha_sim.model.params import pack
from eha_sim.model.refeeding import accumulator_pressure, check_valve_flow
from eha_sim.solvers.linear import LinearEhaPlant, linearise


def settle(plant, dt, n, voltage, force=0.0):
    for _ in range(n):
        plant.step(dt, voltage, force)
    return plant.state


def test_no_load_motor_speed(params):
    """Free piston, no friction: the motor runs at K_i U / (K_i K_c + R k_fric) (eq. 1)."""
    p = params.with_(friction_model="viscous", viscous_friction=0.0)
    u = 20.0
    plant = EhaPlant(p)
    s0 = settle(plant, 1e-3, 200, u)
    s = settle(plant, 1e-3, 200, u)
    expected = p.torque_constant * u / (
        p.torque_constant * p.back_emf_constant + p.winding_resistance * p.motor_viscous_friction)
    assert s.motor_speed == pytest.approx(expected, rel=1e-4)
    assert s.current == pytest.approx(p.motor_viscous_friction * expected / p.torque_constant, rel=1e-3)
    # the piston follows the pump flow D omega / A on average (leakage is nil at zero load
    # pressure; without damping the hydraulic resonance rings on top)
    mean_v = (s.position - s0.position) / (s.time - s0.time)
    assert mean_v == pytest.approx(p.pump_displacement * expected / p.piston_area, rel=2e-3)


def _stall_answer(p, u):
    """Steady state with the piston held: solve eqs. (1)-(3), (6)-(7) for omega, i, P1, P2.

    Case drains at constant P_ac (no refeeding)."""
    kc, ki, r, kf, d = (p.back_emf_constant, p.torque_constant, p.winding_resistance,
                        p.motor_viscous_friction, p.pump_displacement)
    kip, kep, kij, pac = (p.pump_internal_leakage, p.pump_external_leakage,
                          p.jack_internal_leakage, p.accumulator_initial_pressure)
    # unknowns z = (omega, i, P1, P2)
    a = np.array([
        [kc, r, 0, 0],                                   # U = K_c omega + R i
        [-kf, ki, -d, d],                                # K_i i = k_fric omega + D (P1 - P2)
        [d, 0, -(kip + kij) - kep, kip + kij],           # Q_1 = jack leakage (v = 0)
        [d, 0, -(kip + kij), kip + kij + kep],           # Q_2 = jack leakage
    ])
    b = np.array([u, 0, -kep * pac, kep * pac])
    return np.linalg.solve(a, b)


def test_stall_pressure_and_leakage_flow_at_held_pressure(params):
    """Piston on its end stop: the pump holds a stall pressure and turns only to feed leakage."""
    p = params.with_(refeeding=False)
    u = 0.5
    x0 = m.initial_state(pack(p)[0], position=p.stroke / 2)
    s = settle(EhaPlant(p, x0), 0.02, 1500, u)
    omega, i, p1, p2 = _stall_answer(p, u)
    assert abs(s.velocity) < 1e-9
    assert s.p1 - s.p2 == pytest.approx(p1 - p2, rel=1e-4)
    assert s.p1 == pytest.approx(p1, rel=1e-4) and s.p2 == pytest.approx(p2, rel=1e-4)
    assert s.current == pytest.approx(i, rel=1e-4)
    # below the leak-free stall pressure K_i U / (R D): feeding the leakage costs back-EMF
    assert s.p1 - s.p2 < p.torque_constant * u / (p.winding_resistance * p.pump_displacement)
    # leakage flow at the held pressure: internal (pump + jack) plus external, fed by D omega
    dp = s.p1 - s.p2
    leak = ((p.pump_internal_leakage + p.jack_internal_leakage) * dp
            + p.pump_external_leakage * (s.p1 - p.accumulator_initial_pressure))
    assert p.pump_displacement * s.motor_speed == pytest.approx(leak, rel=1e-3)
    assert leak == pytest.approx(p.pump_displacement * omega, rel=1e-4)


def test_current_protection_caps_the_current(params):
    """Full voltage into a held piston: current reaches I_max but never exceeds it (Fig. 2)."""
    x0 = m.initial_state(pack(params)[0], position=params.stroke / 2)
    plant = EhaPlant(params, x0)
    peak, seen = 0.0, False
    for _ in range(300):
        plant.step(1e-3, 270.0, 0.0)
        peak = max(peak, abs(plant.state.current))
        seen |= "current_limited" in plant.conditions
    assert peak <= params.current_limit * (1 + 1e-6)
    assert peak > 0.99 * params.current_limit
    assert seen  # (until the relief valve opens and the stall torque falls below the limit)


def test_conservation_of_oil_in_the_closed_circuit(params):
    """(V1/B) dP1/dt + (V2/B) dP2/dt + dV_acc/dt = 0 (eqs. 2-7): the circuit loses no oil.

    Checked at random states, with the check valves open and closed and pressures above the
    cavitation range (where the bulk modulus is B)."""
    p, table = pack(params)
    rng = np.random.default_rng(1)
    dydt = np.empty(m.N_STATES)
    open_seen = 0
    for _ in range(500):
        y = np.array([rng.uniform(-60, 60), rng.uniform(-1200, 1200), 0.0,
                      rng.uniform(-0.05, 0.05), rng.uniform(-0.3, 0.3),
                      rng.uniform(2e5, 4e7), rng.uniform(2e5, 4e7), rng.uniform(-5e-5, 5e-5)])
        u = np.array([rng.uniform(-270, 270), rng.uniform(-2e4, 2e4)])
        m.rhs(y, u, p, table, dydt)
        v1 = params.chamber1_volume + params.piston_area * y[StateIndex.POSITION]
        v2 = params.chamber2_volume - params.piston_area * y[StateIndex.POSITION]
        b = params.bulk_modulus
        balance = v1 / b * dydt[StateIndex.P1] + v2 / b * dydt[StateIndex.P2] + dydt[StateIndex.ACC_OIL]
        scale = abs(v1 / b * dydt[StateIndex.P1]) + abs(dydt[StateIndex.ACC_OIL]) + 1e-12
        assert abs(balance) <= 1e-9 * scale
        open_seen += m.conditions(y, u, p, table) & m.CHECK_VALVE_OPEN > 0
    assert open_seen > 10  # the check valves were exercised (the relief valves above 28 MPa)


def test_oil_is_conserved_over_a_run(params):
    """Along an integrated step and 10 kN load (refeeding circuit at work, check valves opening
    and closing), sum_i int V_i(x)/B dP_i + V_acc, the oil the chambers and the accumulator
    hold, stays what it was: the circuit and the integrator lose no oil."""
    from eha_controller.pid import PositionController
    from eha_sim.experiments.scenarios import controller_config

    plant, ctrl = EhaPlant(params), PositionController(controller_config({}))
    a, b, dt = params.piston_area, params.bulk_modulus, 1e-4
    prev, held, exchanged, u, opened = plant.state, 0.0, 0.0, 0.0, []
    for k in range(35_000):  # 3.5 s in 0.1 ms steps, the controller at 1 kHz
        if k % 10 == 0:
            u = ctrl.update(0.01, prev.position, prev.velocity, 1e-3)
        plant.step(dt, u, 1e4 if k * dt >= 2.5 else 0.0)
        s = plant.state
        v1 = params.chamber1_volume + a * 0.5 * (s.position + prev.position)
        v2 = params.chamber2_volume - a * 0.5 * (s.position + prev.position)
        d_acc = s.acc_oil_volume - prev.acc_oil_volume
        held += v1 / b * (s.p1 - prev.p1) + v2 / b * (s.p2 - prev.p2) + d_acc
        exchanged += abs(d_acc)
        opened.append("check_valve_open" in plant.conditions)
        prev = s
    assert exchanged > 1e-6  # m^3: the accumulator did trade oil with the chambers
    switches = sum(a != b for a, b in zip(opened[:-1], opened[1:], strict=True))
    assert switches >= 4, switches  # through check valves that opened and closed again
    assert abs(held) < 1e-5 * exchanged


def test_friction_curves_at_known_points(params):
    """Eqs. (9)-(10) at known velocities, and the stick law of eq. (9)."""
    fc, fs, kv, alpha, beta = (params.coulomb_friction, params.static_friction,
                               params.viscous_friction, params.stribeck_velocity,
                               params.tanh_velocity)
    tanh_p, _ = pack(params)
    sign_p, _ = pack(params.with_(friction_model="stribeck_sign"))
    visc_p, _ = pack(params.with_(friction_model="viscous"))
    for v in (1e-4, 1e-3, 1e-2, 0.1):
        magnitude = fc + (fs - fc) * math.exp(-v / alpha) + kv * v
        assert friction_force(v, 0.0, sign_p) == pytest.approx(magnitude, rel=1e-12)
        assert friction_force(-v, 0.0, sign_p) == pytest.approx(-magnitude, rel=1e-12)
        assert friction_force(v, 0.0, tanh_p) == pytest.approx(magnitude * math.tanh(v / beta))
        assert friction_force(v, 0.0, visc_p) == pytest.approx(kv * v)
    # at v = beta the tanh model gives tanh(1) of the static bracket
    assert friction_force(beta, 0.0, tanh_p) == pytest.approx(
        (fc + (fs - fc) * math.exp(-beta / alpha) + kv * beta) * math.tanh(1.0))
    # the Stribeck dip: friction falls from F_s towards F_c, then rises with viscosity
    assert friction_force(1e-5, 0.0, sign_p) == pytest.approx(fs, rel=0.02)
    assert friction_force(5e-3, 0.0, sign_p) < friction_force(1e-5, 0.0, sign_p)
    # stuck: friction balances the applied force up to F_s, then breaks away
    assert friction_force(0.0, 450.0, sign_p) == 450.0
    assert friction_force(0.0, -2000.0, sign_p) == -fs


def test_accumulator_law(params):
    """Eq. (5): P_ac = P_aci V_gasi^k / (V_gasi - int Q_ac)^k."""
    p, _ = pack(params)
    pac, vg, k = (params.accumulator_initial_pressure, params.accumulator_initial_gas_volume,
                  params.polytropic_exponent)
    assert accumulator_pressure(0.0, p) == pytest.approx(pac)
    assert accumulator_pressure(vg / 2, p) == pytest.approx(pac * 2**k)
    assert accumulator_pressure(-vg, p) == pytest.approx(pac * 0.5**k)
    # the product P V^k is constant (GasCons of Fig. 7)
    for v in (-5e-5, 1e-5, 1e-4):
        assert accumulator_pressure(v, p) * (vg - v) ** k == pytest.approx(pac * vg**k)


def test_check_valve_table(params):
    table = pack(params)[1][0]  # line 1's valve (line 2's is the same)
    assert check_valve_flow(-1e5, table) == 0.0
    assert check_valve_flow(1.5e4, table) == 0.0           # below cracking
    assert check_valve_flow(1e5, table) == pytest.approx(params.check_valve_flow[2])
    assert check_valve_flow(3e5, table) == pytest.approx(
        np.mean(params.check_valve_flow[2:4]))              # linear between breakpoints


def test_end_stop_holds_the_piston_in_the_stroke(params):
    plant = EhaPlant(params)
    xs = []
    for _ in range(600):
        plant.step(1e-3, 270.0, 0.0)  # full speed into the +x end
        xs.append(plant.state.position)
    x_max = params.stroke / 2
    # the current-limited stall force (~64 kN) presses ~0.7 mm into the 1e8 N/m stop
    assert max(xs) < x_max + 2e-3
    assert xs[-1] > x_max - 1e-4 and "end_stop" in plant.conditions
    assert np.all(np.isfinite(plant.y))
    assert params.chamber2_volume - params.piston_area * max(xs) > 0


def test_cavitation_is_bounded_and_reported(params):
    """Without refeeding, a pulled piston cannot take a chamber below vapour pressure."""
    p = params.with_(refeeding=False)
    plant = EhaPlant(p)
    lowest, seen = np.inf, False
    for _ in range(200):
        plant.step(1e-3, 0.0, -2.0e4)  # 20 kN pulling towards +x expands chamber 1
        s = plant.state
        lowest = min(lowest, s.p1, s.p2)
        seen |= "cavitation" in plant.conditions
    assert seen
    assert lowest >= p.vapour_pressure - 1.0  # approached from above, within 1 Pa
    assert lowest < p.cavitation_pressure


def test_nonzero_initial_state(params):
    """A run continued from a saved non-zero state goes on exactly as the original."""
    a = EhaPlant(params)
    for k in range(300):
        a.step(1e-3, 60.0, 2e3 if k > 150 else 0.0)
    saved = a.state
    assert saved.position > 0.005 and saved.p1 > saved.p2 and saved.motor_speed > 0
    b = EhaPlant(params, saved)
    assert b.time == saved.time and b.state == saved
    for _ in range(50):
        a.step(1e-3, -30.0, 2e3)
        b.step(1e-3, -30.0, 2e3)
    # within the error control: only the step-size history differs
    assert b.state.position == pytest.approx(a.state.position, abs=1e-9)
    with pytest.raises(ValueError, match="finite"):
        EhaPlant(params, np.full(m.N_STATES, np.nan))


def test_linear_model_is_the_linearisation_of_the_nonlinear_one(params):
    a, b, y0 = linearise(params)
    # a few entries with a known closed form
    assert a[StateIndex.P1, StateIndex.VELOCITY] == pytest.approx(-params.bulk_modulus * params.piston_area
                                                / params.chamber1_volume, rel=1e-6)
    assert a[StateIndex.VELOCITY, StateIndex.VELOCITY] == pytest.approx(
        -params.viscous_friction / params.moving_mass)
    assert b[StateIndex.CURRENT, 0] == pytest.approx(1 / params.winding_inductance)
    assert b[StateIndex.VELOCITY, 1] == pytest.approx(-1 / params.moving_mass)
    # small signals: the linear plant follows the nonlinear one without refeeding, viscous
    nl = EhaPlant(params.with_(refeeding=False, friction_model="viscous"))
    lin = LinearEhaPlant(params)
    for k in range(100):
        u = 1.0 if k < 50 else -1.0
        nl.step(1e-3, u, 0.0)
        lin.step(1e-3, u, 0.0)
    assert lin.state.position == pytest.approx(nl.state.position, rel=1e-3, abs=1e-8)
    assert lin.state.p1 == pytest.approx(nl.state.p1, rel=1e-4)


def test_integrator_step_size_is_independent_of_the_tick(params):
    """The same inputs over 1 ms ticks or 0.25 ms ticks give the same state."""
    a, b = EhaPlant(params), EhaPlant(params)
    for k in range(200):
        u = 100.0 if k < 100 else -50.0
        a.step(1e-3, u, 0.0)
        for _ in range(4):
            b.step(2.5e-4, u, 0.0)
    assert a.state.position == pytest.approx(b.state.position, abs=1e-8)
    assert a.state.p1 == pytest.approx(b.state.p1, rel=1e-6)


def test_relief_valves_bound_the_stall_pressure(params):
    """Full voltage into the end stop: without relief the stall would reach ~64 MPa."""
    plant = EhaPlant(params)
    peak = 0.0
    for _ in range(800):
        plant.step(1e-3, 270.0, 0.0)
        peak = max(peak, plant.state.p1)
    s = plant.state
    assert "relief_open" in plant.conditions and "end_stop" in plant.conditions
    assert params.relief_pressure < s.p1 < params.relief_pressure + 2e6
    assert peak < params.relief_pressure + 3e6
    # the pump's flow now goes through the relief valve at the relief pressure
    q_relief = params.relief_flow_gain * (s.p1 - params.relief_pressure)
    assert q_relief == pytest.approx(params.pump_displacement * s.motor_speed, rel=0.05)


def test_the_safe_state_under_the_load_creeps_at_the_rate_the_damped_motor_and_leakage_allow(params):
    """0 V (the watchdog's safe state) under the paper's 10 kN: the shorted winding is a damper,
    not a brake. On average the pump turns back at omega = -D dP / (K_i K_c / R + k_fric) and,
    with the leakage, lets the piston creep at A v = D omega - (K_ip + K_ij) dP - K_ep (P1 - P_ac),
    about 4.7 mm/s, in stick-slip (the friction's static peak): docs/faults.md."""
    p = params
    plant = EhaPlant(p)
    settle(plant, 1e-3, 1000, 0.0, 1.0e4)  # the line pressures' level settles slowly
    x0, t0, rows = plant.state.position, plant.state.time, []
    for _ in range(2500):
        s = settle(plant, 1e-3, 1, 0.0, 1.0e4)
        rows.append((s.motor_speed, s.p1 - s.p2, s.p1 - s.p_acc, s.velocity))
    omega, dp, p1_ac, v = np.array(rows).T
    v_mean = (s.position - x0) / (s.time - t0)
    damping = p.torque_constant * p.back_emf_constant / p.winding_resistance + p.motor_viscous_friction
    assert omega.mean() == pytest.approx(-p.pump_displacement * dp.mean() / damping, rel=1e-2)
    flow = (p.pump_displacement * omega.mean() - (p.pump_internal_leakage + p.jack_internal_leakage)
            * dp.mean() - p.pump_external_leakage * p1_ac.mean())
    assert v_mean == pytest.approx(flow / p.piston_area, rel=2e-2)
    assert -5.2e-3 < v_mean < -4.2e-3  # m/s: the creep the docs state
    assert np.abs(v).min() < 1e-4 and np.abs(v).max() > 1e-2  # sticks and slips
