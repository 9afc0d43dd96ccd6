"""Holding a steady load, the controller's contract: both default PIDs come to rest under any
load from -15 to +15 kN, without the stick-slip limit cycle the same loops fall into without
the hold logic (config/eha.yaml, hold_*; docs/model.md, "Holding a load")."""

import numpy as np
import pytest

from eha_sim.experiments.metrics import holding
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import Run, Scenario, run_run

LOADS = [-15e3, -10e3, -9e3, -5e3, -2e3, 1.5e3, 2e3, 5e3, 7.5e3, 9e3, 10e3, 12.5e3, 15e3]


def hold(force: float, duration: float = 20.0, plant=None, **controller) -> dict:
    s = Scenario(name="hold", kind="hold", duration=duration, control_period=1e-3,
                 runs=(Run("r", plant=plant or {}, controller=controller),),
                 load=Profile(kind="step", start=0.1, value=force),
                 metrics={"settle_time": 5.0, "last": 2.0, "slip_speed": 1e-3})
    tr = run_run(s, s.runs[0])
    out = holding(tr, 0.1, 5.0, duration - 2.0, 1e-3)
    out["peak_to_peak_last_5_m"] = float(np.ptp(tr["position"][tr["t"] >= duration - 5.0]))
    return out


@pytest.mark.parametrize("mode", ["fixed", "gain_variable"])
def test_both_default_controllers_hold_any_steady_load_at_rest(mode):
    """20 s under each load: no slip in the last 2 s, and at rest or creeping (under 2 um/s;
    the slips of stiction are 43 um at mm/s) within the hold band over the last 5 s, under
    8 um peak-to-peak (6.1 um at 1.5 and 9 kN, the worst of a 0.5 kN grid: docs/model.md).
    Not held here: the settling between 5 and 10 s, a slip into the band at some loads
    (46 um at 8.5 kN, 74 um at 10.5 kN)."""
    for force in LOADS:
        m = hold(force, mode=mode)
        assert m["slips_last"] == 0, (force, m)
        assert m["peak_velocity_last_mps"] < 2e-6, (force, m)
        assert m["peak_to_peak_last_5_m"] < 8e-6, (force, m)
        assert m["final_error_m"] < 31e-6, (force, m)  # within the hold band


def test_without_the_hold_logic_the_gain_variable_pid_hunts():
    """The same loop with hold_band 0 (eq. 11 at standstill, the integral always on): a
    limit cycle of about the stiction slip, tens of slips a second, still there at 20 s."""
    m = hold(5e3, mode="gain_variable", hold_band=0.0)
    assert m["slips_last"] > 50 and m["peak_to_peak_last_5_m"] > 40e-6, m


@pytest.mark.parametrize("mode", ["fixed", "gain_variable"])
def test_with_a_drive_s_sensors_both_controllers_come_to_rest_at_the_setpoint(mode):
    """config/sensors_realistic.yaml (LVDT noise and resolution, eq. 11's velocity from the
    measured position): 20 s under each load, no slip in the last 2 s, under 2 um
    peak-to-peak over the last 5 s (true position; at most 1.0 um on a 2 kN grid from -15 to
    +15 kN), within 3 um of the setpoint at the end (1.7 um at most: the noise keeps the
    standstill test from holding the integral for long, so it closes the band's error).
    Not held: the settling between 5 and 6 s (slips of 75-78 um then at 7.5-10 kN)."""
    import yaml

    from eha_sim.model.params import config_dir

    doc = yaml.safe_load((config_dir() / "sensors_realistic.yaml").read_text())
    sensors = doc["eha_plant"]["ros__parameters"]
    controller = {**doc["eha_controller"]["ros__parameters"], "mode": mode}
    for force in (-10e3, 2e3, 7.5e3, 10e3, 15e3):
        m = hold(force, plant=sensors, **controller)
        assert m["slips_last"] == 0, (force, m)
        assert m["peak_to_peak_last_5_m"] < 2e-6, (force, m)
        assert m["final_error_m"] < 3e-6, (force, m)
