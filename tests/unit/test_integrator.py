"""The fast integrator against the stiff reference solver (scipy Radau, rtol 1e-10)."""

import numpy as np
import pytest

from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.scenarios import build, load_scenarios
from eha_sim.solvers.radau import ReferencePlant


def _both(scenario, duration):
    out = []
    for ref in (False, True):
        plant, ctrl = build(scenario, scenario.runs[0])
        if ref:
            plant = ReferencePlant(plant.params)
        out.append(run_closed_loop(plant, ctrl, scenario.setpoint, scenario.load, duration,
                                   scenario.control_period))
    return out


def test_step_and_load_agrees_with_reference():
    """Step, current limit, stick-slip, load step with check valves and cavitation range."""
    s = load_scenarios()["step_load"]
    s = s.__class__(**{**s.__dict__, "load": s.load.__class__(kind="step", start=0.3, value=1e4)})
    fast, ref = _both(s, 0.5)
    assert np.abs(fast["position"] - ref["position"]).max() < 1e-7
    assert np.abs(fast["p1"] - ref["p1"]).max() < 1e3  # Pa, of up to ~17 MPa
    assert np.abs(fast["current"] - ref["current"]).max() < 1e-2


def test_low_velocity_stick_slip_agrees_with_reference():
    s = load_scenarios()["low_velocity"]
    fast, ref = _both(s, 1.5)
    assert np.abs(fast["position"] - ref["position"]).max() < 1e-7
    assert np.abs(fast["velocity"]).max() > 1e-3  # a slip happened in the window


# States whose regimes cover every branch of the model, each away from its kinks.
_REGIMES = ["rest", "moving", "current_limited", "end_stop", "relief_open", "cavitating",
            "check_valve_open", "no_refeeding", "viscous", "sign_sliding", "sign_stuck"]


@pytest.mark.parametrize("regime", _REGIMES)
def test_the_jacobian_is_the_models_slope(params, regime):
    """The hand-written Jacobian equals central differences of the right-hand side, entry by
    entry, in every regime (a term of the model left out of it would fail here)."""
    from eha_sim.model import assembled as model
    from eha_sim.model.assembled import N_STATES, StateIndex
    from eha_sim.model.jacobian import jacobian
    from eha_sim.model.params import pack

    changes = {"no_refeeding": {"refeeding": False}, "viscous": {"friction_model": "viscous"},
               "sign_sliding": {"friction_model": "stribeck_sign"},
               "sign_stuck": {"friction_model": "stribeck_sign", "stick_velocity": 1e-5}}
    p, table = pack(params.with_(**changes.get(regime, {})))
    y = model.initial_state(p)
    u = np.array([5.0, 2000.0])
    if regime != "rest":
        y[[StateIndex.CURRENT, StateIndex.SPEED, StateIndex.VELOCITY, StateIndex.ACC_OIL]] = [
            12.0, 300.0, 0.05, 1e-6]
        y[[StateIndex.POSITION, StateIndex.P1, StateIndex.P2]] = [0.01, 3e6, 1.2e6]
    if regime == "current_limited":
        u[0] = 250.0
    if regime == "end_stop":
        y[StateIndex.POSITION] = params.stroke / 2 + 1e-4
    if regime == "relief_open":
        y[StateIndex.P1] = params.relief_pressure + 2e5
    if regime == "cavitating":
        y[StateIndex.P2] = 0.5 * params.cavitation_pressure
    if regime == "check_valve_open":
        # both lines under the accumulator, P_ac - P_line between two breakpoints
        y[[StateIndex.P1, StateIndex.P2]] = model.initial_state(p)[StateIndex.P1] - [3e5, 2e5]
    if regime == "sign_stuck":
        y[StateIndex.VELOCITY] = 2e-6
    typical = np.array([1.0, 10.0, 1.0, 1e-3, 1e-3, 1e5, 1e5, 1e-4])
    central = np.empty((N_STATES, N_STATES))
    up, down = np.empty(N_STATES), np.empty(N_STATES)
    for j in range(N_STATES):
        dy = 1e-6 * max(abs(y[j]), typical[j])
        if regime == "sign_stuck" and j == StateIndex.VELOCITY:
            dy = 1e-9  # inside the stick band
        yj = y.copy()
        yj[j] = y[j] + dy
        model.rhs(yj, u, p, table, up)
        yj[j] = y[j] - dy
        model.rhs(yj, u, p, table, down)
        central[:, j] = (up - down) / (2 * dy)
    analytic = np.empty((N_STATES, N_STATES))
    jacobian(y, u, p, table, analytic)
    # each entry against its row's largest, all as rate changes for typical state changes
    change = np.abs(central) * typical
    bad = np.abs(analytic - central) * typical > 1e-6 * change.max(axis=1, keepdims=True) + 1e-5 * change
    assert not bad.any(), [(r, c, analytic[r, c], central[r, c]) for r, c in np.argwhere(bad)]
    assert np.count_nonzero(analytic) >= 15  # the couplings are there, not a zero matrix


def test_a_compiled_replay_is_the_tick_by_tick_one_bit_for_bit(params):
    from eha_sim.solvers.plant import EhaPlant

    rng = np.random.default_rng(3)
    volts, forces = rng.uniform(-60, 60, 300), np.repeat([0.0, 8e3, -4e3], 100)
    one, many = EhaPlant(params), EhaPlant(params)
    states = []
    for v, f in zip(volts, forces, strict=True):
        one.step(1e-3, v, f)
        states.append(one.y)
    assert np.array_equal(many.replay(1e-3, volts, forces), np.array(states))
    assert many.time == pytest.approx(one.time) and np.array_equal(many.stats, one.stats)
