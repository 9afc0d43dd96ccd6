"""Injected faults, each by its physics: what the fault does to the actuator, in numbers."""

import math

import numpy as np
import pytest

from eha_controller import PositionController
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.faults import Fault, FaultError, FaultState, parse_faults
from eha_sim.model.sensors import CHANNELS, Sensors, SensorSpec
from eha_sim.solvers.plant import EhaPlant

DT = 1e-3
STEP = Profile(kind="step", start=0.0, value=0.01)
LOAD = Profile(kind="step", start=0.5, value=1e4)


def run(params, faults, duration=1.0, setpoint=STEP, load=LOAD, sensors=None, **controller):
    plant = EhaPlant(params)
    sensors = sensors or Sensors({}, DT)
    state = FaultState(*plant.packed, sensors, faults)
    return run_closed_loop(plant, PositionController(controller_config(controller)), setpoint,
                           load, duration, DT, sensors, state)


def test_no_fault_leaves_the_loop_as_it_was(params):
    plain = run_closed_loop(EhaPlant(params), PositionController(controller_config({})), STEP,
                            LOAD, 1.0, DT)
    healthy = run(params, [Fault("pump_internal_leakage", 1.0)])
    assert np.array_equal(plain["position"], healthy["position"])


def test_pump_leakage_makes_the_motor_turn_faster_by_the_leakage_over_the_displacement(params):
    """Holding the 10 kN load, the pump turns just fast enough to make up for what leaks; with
    the internal leakage x3 it turns faster by the extra leakage over the displacement."""
    k = 3.0
    tail = slice(-1000, None)  # the last second of a steady hold
    runs = [run(params, [Fault("pump_internal_leakage", f)], 5.0) for f in (1.0, k)]
    (w_a, dp_a), (w_b, dp_b) = [(tr["motor_speed"][tail].mean(),
                                 (tr["p1"] - tr["p2"])[tail].mean()) for tr in runs]
    for tr in runs:
        assert np.abs(tr["velocity"][tail]).max() < 1e-5  # held
    extra = params.pump_internal_leakage * (k * dp_b - dp_a)  # m^3/s more through the pump
    assert w_b - w_a == pytest.approx(extra / params.pump_displacement, rel=0.05)
    assert w_b - w_a > 9.0  # rad/s: 2 x 1e-13 x ~10 MPa / 2e-7


def test_a_ramped_fault_grows_along_its_ramp():
    f = Fault("pump_internal_leakage", 5.0, start=1.0, ramp=2.0)
    assert [f.effect(t) for t in (0.5, 1.0, 2.0, 3.0, 9.0)] == [1.0, 1.0, 3.0, 5.0, 5.0]
    p, table = np.ones(40), np.ones((2, 2, 4))
    state = FaultState(p, table, None, [f])
    from eha_sim.model.params import ParamIndex
    state.apply(2.0)
    assert p[ParamIndex.KIP] == 3.0 and p[ParamIndex.KEP] == 1.0


def test_precharge_loss_lowers_the_accumulator_by_eq_5_and_the_chambers_drain_to_it(params):
    """30 % of the gas lost at 0.5 s, the piston held at rest: the accumulator pressure falls
    by 30 % at once (eq. 5 at the same oil volume); the chambers, now above it, drain into
    it through the pump's external leakage, dP/dt = -(B / V_0) K_ep (P - P_ac)."""
    loss, k = 0.3, 500
    tr = run(params, [Fault("accumulator_gas_loss", loss, start=0.5)], 4.0, setpoint=Profile(),
             load=Profile())
    v_oil = tr["acc_oil_volume"][k]
    eq5 = (1 - loss) * params.accumulator_initial_pressure * (
        params.accumulator_initial_gas_volume
        / (params.accumulator_initial_gas_volume - v_oil)) ** params.polytropic_exponent
    assert tr["p_acc"][k] == pytest.approx(eq5, rel=1e-12)
    assert tr["p_acc"][k - 1] == pytest.approx(params.accumulator_initial_pressure)
    rate = params.bulk_modulus * params.pump_external_leakage / params.chamber1_volume
    gap = tr["p1"] - tr["p_acc"]
    assert gap[-1] == pytest.approx(gap[k] * math.exp(-rate * (tr["t"][-1] - 0.5)), rel=0.03)
    assert np.array_equal(tr["p1"], tr["p2"]) or np.allclose(tr["p1"], tr["p2"], rtol=1e-9)


def test_a_check_valve_stuck_closed_lets_the_low_side_cavitate_under_the_load(params):
    """Healthy, the refeeding circuit holds the low side near P_ac under the load step; with
    line 2's valve stuck closed it falls to the vapour pressure, as the linear model (which
    has no circuit) falls below P_ac, and the plant reports cavitation."""
    healthy = run(params, [], 0.6)
    plant = EhaPlant(params)
    state = FaultState(*plant.packed, None, [Fault("check_valve_2", 0.0)])
    stuck = run_closed_loop(plant, PositionController(controller_config({})), STEP, LOAD,
                            0.6, DT, None, state)
    window = slice(500, None)
    assert healthy["p2"][window].min() > 0.85e6
    assert stuck["p2"][window].min() < params.cavitation_pressure
    assert stuck["p2"][window].min() == pytest.approx(params.vapour_pressure, rel=0.01)
    from eha_sim.solvers import make_plant
    linear = run_closed_loop(make_plant("linear", params), PositionController(
        controller_config({})), STEP, LOAD, 0.6, DT)
    assert linear["p2"][window].min() < params.accumulator_initial_pressure  # no circuit
    k = 500 + int(np.argmin(stuck["p2"][window]))
    y = [stuck[c][k] for c in ("current", "motor_speed", "motor_angle", "position", "velocity",
                               "p1", "p2", "acc_oil_volume")]
    assert "cavitation" in EhaPlant(params, np.array(y)).conditions  # what the node reports


def test_a_check_valve_stuck_open_ties_its_line_to_the_accumulator(params):
    """Line 1's valve stuck fully open: line 1 cannot hold pressure against the load (it
    drains to the accumulator), so the piston gives way to the 10 kN load."""
    healthy = run(params, [], 1.0)
    stuck = run(params, [Fault("check_valve_1_open", 1.0, start=0.4)], 1.0)
    assert abs(healthy["position"][-1] - 0.01) < 1e-3
    assert stuck["p1"][-1] < 2e6  # near P_ac, not the ~11 MPa that holds the load
    assert stuck["position"][-1] < healthy["position"][-1] - 5e-3


def test_a_valve_held_partly_off_its_seat_leaks_back_beside_its_own_flow(params):
    from eha_sim.model.refeeding import check_valve_flow
    plant = EhaPlant(params)
    p, table = plant.packed
    healthy = table.copy()
    FaultState(p, table, None, [Fault("check_valve_2_open", 0.1)]).apply(0.0)
    full = params.check_valve_flow[-1] / params.check_valve_pressure[-1]
    for dp in (-2e6, -1e5, 0.0, 1e5, 3e5):
        leak = 0.1 * full * dp
        assert check_valve_flow(dp, table[1]) == pytest.approx(
            check_valve_flow(dp, healthy[1]) + leak, abs=1e-12)
        assert check_valve_flow(dp, table[0]) == check_valve_flow(dp, healthy[0])  # line 1 as it was


def test_winding_resistance_up_lowers_the_current_limited_stall_force(params):
    """At the end stop under full voltage the motor stalls at the current the protection
    allows: its voltage band is the healthy R I_max (firmware), so with R x k the winding
    carries I_max / k and the stall force falls by k (below the relief valve's 28 MPa)."""
    k = 4.0
    beyond = Profile(kind="step", value=0.06)  # a setpoint past the end stop: full voltage
    tr = run(params, [Fault("winding_resistance", k)], 4.0, setpoint=beyond, load=Profile())
    # with the current held at its limit nothing damps the motor inertia on the oil spring:
    # the pressure rings around the stall balance for seconds; the mean of the last 2 s
    tail = slice(-2000, None)
    assert tr["position"][tail].min() > params.stroke / 2  # on the end stop
    current = tr["current"][tail].mean()
    assert current == pytest.approx(params.current_limit / k, rel=0.01)
    force = params.piston_area * (tr["p1"] - tr["p2"])[tail].mean()
    stall = params.torque_constant * params.current_limit / k / params.pump_displacement \
        * params.piston_area
    assert force == pytest.approx(stall, rel=0.02)
    healthy = run(params, [], 4.0, setpoint=beyond, load=Profile())
    assert params.piston_area * (healthy["p1"] - healthy["p2"])[tail].mean() > 1.5 * force


def test_a_position_bias_fault_moves_the_piston_not_the_reading(params):
    bias = 5e-4
    tr = run(params, [Fault("position_bias", bias, start=0.3)], 1.0, load=Profile())
    healthy = run(params, [], 1.0, load=Profile())
    assert np.array_equal(tr["position"][:300], healthy["position"][:300])
    assert healthy["position"][-1] - tr["position"][-1] == pytest.approx(bias, rel=0.05)
    assert tr["measured_position"][-1] - tr["position"][-1] == pytest.approx(bias, rel=1e-9)


def test_sensor_faults_stuck_drift_dropout_noise(params):
    sensors = Sensors({"p1": SensorSpec(noise=1e4)}, DT, 2)
    tr = run(params, [Fault("position_stuck", 1, start=0.2), Fault("p1_drift", 1e6, start=0.5),
                      Fault("p1_noise", 3.0, start=0.5), Fault("current_dropout", 1)], 0.8,
             load=Profile(), sensors=sensors)
    m = tr["measured_position"]
    assert np.all(m[200:] == m[200]) and m[200] != m[0]  # stuck at its first value
    assert np.all(np.isnan(tr["measured_current"]))
    err = tr["measured_p1"] - tr["p1"]
    assert np.std(err[:500]) == pytest.approx(1e4, rel=0.15)
    t = tr["t"][600:]
    drift = err[600:] - 1e6 * (t - 0.5)
    assert np.std(drift) == pytest.approx(3e4, rel=0.15) and abs(np.mean(drift)) < 1e4


def test_a_stuck_sensor_holds_its_first_value_whatever_the_others_are():
    values = {c: 0.0 for c in CHANNELS}
    for specs in ({}, {"p1": SensorSpec(noise=1.0)}):
        sensors = Sensors(specs, DT)
        state = FaultState(np.ones(40), np.ones((2, 2, 5)), sensors,
                           [Fault("position_stuck", 1, start=2 * DT)])
        out = []
        for k in range(4):
            state.apply(k * DT)
            out.append(sensors.measure({**values, "position": float(k)}, k * DT)["position"])
        assert out == [0.0, 1.0, 2.0, 2.0], specs


def test_dropped_frames_hold_the_last_voltage_until_they_are_back(params):
    tr = run(params, [Fault("position_dropout", 1, start=0.1, end=0.12)], 0.15)
    k, back = 100, 120
    assert np.all(np.isnan(tr["measured_position"][k:back]))
    assert np.all(tr["voltage"][k:back] == tr["voltage"][k - 1])
    assert not np.isnan(tr["measured_position"][back]) and tr["voltage"][back] != tr["voltage"][k]


@pytest.mark.parametrize("text, words", [
    ("pump_internal_leakage size=-2", "must be >= 0"),
    ("pump_leak size=2", "unknown fault 'pump_leak'"),
    ("friction", "give its size"),
    ("accumulator_gas_loss size=1", r"in \[0, 1\)"),
    ("position_stuck size=2", "0 or 1"),
    ("friction size=2 start=-1", "must be >= 0 s"),
    ("friction size=x", "not key=number"),
    ("friction size=2 start=1 end=0.5", "must be after start"),
    ("winding_resistance size=0", "must be > 0"),
    ("friction size=2 foo=1", r"fault friction: unknown key\(s\) \['foo'\]; a fault has name, "
                              "size, start, ramp, end"),
    ("friction size=2 ramp", "ramp=None must be a finite number"),
])
def test_bad_fault_requests_are_refused_with_the_reason(text, words):
    with pytest.raises(FaultError, match=words):
        parse_faults([text])


def test_a_fault_named_twice_is_refused():
    with pytest.raises(FaultError, match="given twice"):
        parse_faults(["friction size=2", "friction size=3"])


def test_faults_on_the_linear_model_are_refused(params):
    from eha_sim.solvers import make_plant
    with pytest.raises(ValueError, match="nonlinear"):
        FaultState(*make_plant("linear", params).packed, None, [])


def test_a_fault_without_a_start_starts_when_it_is_set():
    f = Fault.parse("friction size=2", default_start=1.5)
    assert f.start == 1.5 and f.start_by_default
    assert not Fault.parse("friction size=2 start=0.5", default_start=1.5).start_by_default
