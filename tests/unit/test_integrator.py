"""The fast integrator against the stiff reference solver (scipy Radau, rtol 1e-10)."""

import numpy as np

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
