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


@pytest.mark.parametrize("state", ["rest", "moving", "end_stop", "relief_open", "cavitating"])
def test_the_grouped_jacobian_is_the_column_by_column_one_bit_for_bit(params, state):
    """The columns perturbed together share no row of the model's Jacobian, in every regime
    (a coupling added to the model later would make this fail, not a silently zero entry)."""
    from eha_sim.model import assembled as model
    from eha_sim.model.assembled import N_STATES, S
    from eha_sim.model.params import pack
    from eha_sim.solvers.plant import ATOL
    from eha_sim.solvers.rosenbrock import _jacobian

    p, table = pack(params)
    y = model.initial_state(p)
    u = np.array([5.0, 2000.0])
    if state != "rest":
        y[[S.CURRENT, S.SPEED, S.VELOCITY, S.ACC_OIL]] = [12.0, 300.0, 0.05, 1e-6]
    if state == "end_stop":
        y[S.POSITION] = params.stroke / 2 + 1e-4
    if state == "relief_open":
        y[S.P1] = params.relief_pressure + 2e5
    if state == "cavitating":
        y[S.P2] = 0.5 * params.cavitation_pressure
    f0, ftmp, ytmp = np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES)
    model.rhs(y, u, p, table, f0)
    grouped = np.empty((N_STATES, N_STATES))
    _jacobian(y, u, p, table, f0, ATOL, grouped, ytmp, ftmp)
    dense = np.empty((N_STATES, N_STATES))
    for j in range(N_STATES):
        yj = y.copy()
        dy = 1.5e-8 * max(abs(y[j]), ATOL[j])
        yj[j] = y[j] + dy
        model.rhs(yj, u, p, table, ftmp)
        dense[:, j] = (ftmp - f0) / dy
    assert np.array_equal(grouped, dense)
