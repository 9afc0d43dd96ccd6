"""The paper's results, asserted with numbers on the scenarios of config/scenarios.yaml, and
what docs/results.md says of the variants in config/variants.yaml."""

import numpy as np
import pytest

from eha_sim.experiments import claims, evaluate, load_scenarios, run_scenario
from eha_sim.model.params import config_dir, load_params

SCENARIOS = load_scenarios()
VARIANTS = load_scenarios(config_dir() / "variants.yaml")


def variant(name: str) -> dict[str, dict[str, float]]:
    """The metrics of each run of a variant."""
    return evaluate(VARIANTS[name], run_scenario(VARIANTS[name]))


@pytest.fixture(scope="module")
def results():
    out = {}
    for name, s in SCENARIOS.items():
        trajectories = run_scenario(s)
        out[name] = (trajectories, evaluate(s, trajectories))
    return out


def test_step_and_load_fig14(results):
    tr, m = results["step_load"]
    r = m["nonlinear"]
    assert r["rise_time_s"] < 0.15
    assert r["overshoot_pct"] < 10.0
    assert r["settling_time_s"] < 1.0                  # settles well before the load at 2.5 s
    assert 0.5e-3 < r["load_deviation_m"] < 5e-3       # the 10 kN step visibly sags the piston
    assert r["load_recovery_s"] < 0.5                  # and the PID pulls it back
    assert r["final_error_m"] < r["settle_band_m"]
    x = tr["nonlinear"]["position"]
    assert abs(x[-1] - 0.01) < 2e-4


def test_refeeding_versus_linear_figs15_16(results):
    _, m = results["refeeding"]
    nl, lin = m["with_refeeding"], m["linear"]
    p_ac = nl["p_acc_pa"]
    assert nl["ripple_pa"] < 0.7 * lin["ripple_pa"]    # the circuit damps the pressure ripple
    assert nl["min_p2_pa"] > 0.8 * p_ac                # low side held near P_ac
    assert lin["min_p2_pa"] < -2e6                     # linear model: far below zero absolute
    assert nl["max_p1_pa"] - nl["min_p2_pa"] > 10e6    # the load is carried in both
    assert lin["max_p1_pa"] > 5e6


def test_the_ripple_claim_depends_on_its_window():
    """What docs/results.md says of the ripple window: the claim holds from 20 ms after the step
    (the ring), not over the first swing, and not after 0.1 s (the check valves' steps)."""
    first_swing, later = variant("ripple_first_swing"), variant("ripple_late")
    assert first_swing["with_refeeding"]["ripple_pa"] == pytest.approx(
        first_swing["linear"]["ripple_pa"], rel=0.1)
    assert later["with_refeeding"]["ripple_pa"] > 5 * later["linear"]["ripple_pa"]


def test_low_velocity_oscillation_fig17(results):
    s = SCENARIOS["low_velocity"]
    v_ramp = s.metrics["ramp_speed"]
    _, m = results["low_velocity"]
    st, vi = m["stribeck"], m["viscous_only"]
    assert st["peak_velocity_mps"] > 50 * v_ramp       # slips of ~mm/s on a 0.075 mm/s ramp
    assert st["slip_events"] >= 3
    assert st["stick_fraction"] > 0.1
    assert st["mean_velocity_mps"] == pytest.approx(v_ramp, rel=0.5)
    assert vi["peak_velocity_mps"] < 2 * v_ramp        # the same loop without Stribeck: smooth
    assert vi["slip_events"] == 0


def test_gain_variable_pid_figs19_20(results):
    _, m = results["friction_compensation"]
    fx, gv = m["fixed"], m["gain_variable"]
    assert gv["rms_error_m"] <= 0.7 * fx["rms_error_m"]
    assert gv["max_error_m"] < fx["max_error_m"]
    trs, _ = results["friction_compensation"]
    assert trs["gain_variable"]["kv"].max() > 5.0      # K_v rose at standstill
    assert np.all(trs["fixed"]["kv"] == 1.0)


def test_stribeck_with_sign_oscillates_too():
    """Eq. (9), the sign form of the Stribeck curve, on the Fig. 17 ramp."""
    v_ramp = VARIANTS["sign_friction"].metrics["ramp_speed"]
    m = variant("sign_friction")["stribeck"]
    assert m["peak_velocity_mps"] > 50 * v_ramp and m["slip_events"] >= 3
    assert m["mean_velocity_mps"] == pytest.approx(v_ramp, rel=0.5)


def test_the_tuning_choices_of_the_ramp_scenarios(results):
    """What docs/results.md says of the gains: with the stiff step-and-load PID the fixed loop
    already tracks the ramp well and eq. (11) on top of it makes it worse, hence the moderate
    base PI; scaling the integral as well as P changes little."""
    stiff = variant("stiff_pid_tracking")
    assert stiff["fixed"]["rms_error_m"] < 20e-6
    assert stiff["gain_variable"]["rms_error_m"] > 3 * stiff["fixed"]["rms_error_m"]
    p = results["friction_compensation"][1]["gain_variable"]["rms_error_m"]
    pi = variant("scaled_pi_tracking")["gain_variable"]["rms_error_m"]
    assert abs(pi - p) < 0.1 * p


def test_a_growing_internal_leakage_under_the_load(results):
    """x10 pump leakage while the load is held: the loop keeps the piston within a fifth of a
    millimetre (the healthy one, still recovering from the load at 3 s, within 60 um), the
    motor speed to hold the load rises six-fold, by the leaked flow."""
    _, m = results["internal_leakage"]
    ok, bad = m["healthy"], m["leaking"]
    assert ok["max_error_after_fault_m"] < 6e-5 < bad["max_error_after_fault_m"] < 2.5e-4
    assert bad["hold_motor_speed_rad_s"] > 5 * ok["hold_motor_speed_rad_s"]
    p, k = load_params(), 10.0  # the scenario's pump_internal_leakage size=10
    leaked = p.pump_internal_leakage * (k * bad["hold_dp_pa"] - ok["hold_dp_pa"]) \
        / p.pump_displacement
    assert bad["hold_motor_speed_rad_s"] - ok["hold_motor_speed_rad_s"] == pytest.approx(
        leaked, rel=0.05)


def test_every_claim_holds(results):
    for name, s in SCENARIOS.items():
        for text, ok in claims(s, results[name][1]):
            assert ok, f"{name}: {text}"


def test_runs_are_deterministic(results):
    s = SCENARIOS["step_load"]
    again = run_scenario(s)["nonlinear"]
    first = results["step_load"][0]["nonlinear"]
    for col in ("position", "p1", "voltage"):
        assert np.array_equal(again[col], first[col])


def test_the_hold_measures_on_a_constructed_signal():
    """A 30 Hz stick-slip cycle of 50 um from 3 s on (rests between slips, 20 mm/s peaks):
    its peak-to-peak and its slips counted; a signal at rest gives 0 and 0."""
    from eha_sim.experiments.closed_loop import Trajectory
    from eha_sim.experiments.metrics import hold_metrics
    from eha_sim.experiments.profiles import Profile
    from eha_sim.experiments.scenarios import Run, Scenario

    s = Scenario(name="hold", kind="hold", duration=6.0, control_period=1e-3,
                 runs=(Run("fixed"),), load=Profile(kind="step", start=0.1, value=5e3),
                 metrics={"settle_time": 2.0, "last": 2.0, "slip_speed": 1e-3})
    t = np.arange(6001) * 1e-3
    phase = (t * 30) % 1.0  # each period: a slip in its first fifth, then rest
    v = np.where((t >= 3) & (phase < 0.2), 20e-3 * np.sin(np.pi * phase / 0.2), 0.0)
    v *= np.where(np.floor(t * 30) % 2 == 0, 1.0, -1.0)  # back and forth
    x = np.cumsum(v) * 1e-3
    zero = np.zeros_like(t)
    m = hold_metrics(s, Trajectory({"t": t, "position": x, "velocity": v, "setpoint": zero}))
    assert m["peak_to_peak_m"] == pytest.approx(2 * 20e-3 * 0.2 / 30 / np.pi, rel=0.02)  # 85 um
    assert m["slips_last"] == 60 and m["peak_velocity_last_mps"] == pytest.approx(20e-3, rel=1e-3)
    rest = hold_metrics(s, Trajectory({"t": t, "position": zero, "velocity": zero, "setpoint": zero}))
    assert rest["peak_to_peak_m"] == 0.0 and rest["slips_last"] == 0
