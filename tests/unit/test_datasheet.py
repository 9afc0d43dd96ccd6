"""The datasheet's measurements check physics: the stepped sines reproduce the linear model's
analytic response, the largest amplitude is bounded by the rate and current limits, the stall
force is what the current limit and the relief valves allow, the stiffness has the integral's
rise and the hydraulic resonance's dip, and eq. (11) lowers the threshold."""

import math
from dataclasses import replace

import numpy as np
import pytest

from eha_sim.experiments import datasheet as ds
from eha_sim.experiments import linear_loop, sinestream


@pytest.fixture(scope="module")
def act():
    return ds.Actuator.of()


@pytest.fixture(scope="module")
def spec():
    return ds.Spec.load()


def test_the_fit_recovers_fundamental_harmonics_and_ignores_a_trend():
    t = np.arange(4000) * 1e-3
    f = 12.5
    y = (0.3 + 0.02 * t + 2.0 * np.cos(2 * np.pi * f * t - 0.4)
         + 0.1 * np.sin(2 * np.pi * 3 * f * t))
    c = sinestream.harmonics(t, y, f)
    assert abs(c[0] - 2.0 * np.exp(-0.4j)) < 1e-9
    assert abs(abs(c[2]) - 0.1) < 1e-9 and abs(c[1]) < 1e-9
    assert math.isclose(sinestream.distortion(c), 0.05, rel_tol=1e-6)


def test_stepped_sines_on_the_linear_model_match_its_analytic_response(act, spec):
    """The linear plant with the plain PID (hold_band 0: the analytic loop has no hold)."""
    act = replace(act, controller=replace(act.controller, hold_band=0.0))
    lin = replace(act, model="linear")
    freqs = [0.53, 2.17, 7.9, 31.3, 133.7]  # no whole number of ticks per period
    exact = linear_loop.responses(act.params, act.controller, act.dt, freqs)
    for response, amplitude in (("position", 1e-4), ("stiffness", 2000.0)):
        for f, h in zip(freqs, exact[response], strict=True):
            row = ds.sine_point(lin, spec, response, amplitude, f)
            assert abs(row["gain_db"] - sinestream.db(h)) < 0.1, (response, f, row)
            dphase = (row["phase_deg"] - math.degrees(np.angle(h)) + 180) % 360 - 180
            assert abs(dphase) < 1.0, (response, f, row)


def test_the_largest_amplitude_is_bounded_by_the_rate_and_current_limits(act, spec):
    p = act.params
    rate = ds.rate_limit(act, spec)["rate_limit_mps"]
    # no load: the motor's speed at the supply voltage, less what its and the piston's
    # viscous friction take
    no_load = p.supply_voltage / p.back_emf_constant * p.pump_displacement / p.piston_area
    assert 0.95 < rate / no_load < 1.0
    # the current limit bounds the rotor's acceleration, and through the pump the piston's
    accel = p.torque_constant * p.current_limit / p.rotor_inertia * p.pump_displacement / p.piston_area
    amp = max(spec.amplitudes)
    rows = [ds.sine_point(act, spec, "position", amp, f) for f in (1.1, 1.7, 2.5, 4, 6, 10)]
    assert all(r["peak_velocity_mps"] <= 1.01 * rate for r in rows)
    assert max(r["peak_velocity_mps"] for r in rows) > 0.98 * rate  # the rate limit is reached
    for r in rows[2:]:  # beyond the corners the fundamental is what the limits allow, and no more
        w = 2 * math.pi * r["frequency_hz"]
        bound = 4 / math.pi * min(rate / (w * amp), accel / (w * w * amp))
        assert 0.85 < r["gain"] / bound < 1.02, r


@pytest.mark.parametrize("current_limit", [60.0, 20.0])  # relief-limited, torque-limited
def test_stall_force_is_what_the_current_limit_and_relief_valves_allow(act, spec, current_limit):
    a = replace(act, params=act.params.with_(current_limit=current_limit))
    row = ds.stall_force(a, spec)
    expected = a.params.piston_area * min(
        a.params.torque_constant * current_limit / a.params.pump_displacement,
        a.params.relief_pressure - a.params.accumulator_initial_pressure)
    assert row["expected_n"] == pytest.approx(expected)
    assert abs(row["stall_force_n"] / expected - 1) < 0.05, row


def test_dynamic_stiffness_rises_at_low_frequency_and_dips_at_the_hydraulic_resonance(act, spec):
    """With the plain PID (hold_band 0): inside the hold band the integral stands still, and
    the 2 kN sine's motion at 0.05 Hz lies in it (docs/datasheet.md)."""
    act = replace(act, controller=replace(act.controller, hold_band=0.0))
    lin = replace(act, model="linear")
    p = act.params
    # the oil springs of both chambers against the moving mass, the pump's rotor held still
    resonance = math.sqrt(p.bulk_modulus * p.piston_area ** 2 * (
        1 / p.chamber1_volume + 1 / p.chamber2_volume) / p.moving_mass) / (2 * math.pi)
    dense = np.geomspace(20.0, 300.0, 400)
    k = np.abs(linear_loop.responses(p, act.controller, act.dt, dense)["stiffness"])
    lin_min = dense[np.argmin(k)]
    assert abs(lin_min / resonance - 1) < 0.1
    for a in (act, lin):
        low = [ds.sine_point(a, spec, "stiffness", 2000.0, f)["gain"] for f in (0.05, 0.3)]
        assert low[0] > 1.3 * low[1], (a.model, low)  # the integral action
    quick = replace(spec, settle_time=1.0)
    mid = ds.sine_point(act, quick, "stiffness", 2000.0, 10.0)["gain"]
    for a in (act, lin):
        assert ds.sine_point(a, quick, "stiffness", 2000.0, lin_min)["gain"] < 0.6 * mid


def test_both_models_locate_the_resonance_on_the_same_fine_grid(act, spec):
    """Around the linear loop's resonance pole the datasheet measures both models at the same
    frequencies, 0.5 % apart: the linear model's dip lies within 1 % of its pole, the
    nonlinear one's inside the grid, both below the stiffness at 10 Hz."""
    pole = linear_loop.resonance(act.params, act.controller, act.dt)
    assert 0 < pole["damping_ratio"] < 0.3
    grid = spec.around(pole["frequency_hz"])
    assert len(grid) == 61 and math.isclose((grid[1] - grid[0]) / pole["frequency_hz"], 0.005)
    k = np.abs(linear_loop.responses(act.params, act.controller, act.dt, grid)["stiffness"])
    assert abs(grid[int(np.argmin(k))] / pole["frequency_hz"] - 1) < 0.01
    assert [t.args[2] for t in ds.tasks(spec, act) if t.args[:1] == ("stiffness",)
            ].count(grid[30]) == 1  # the tasks hold the grid
    quick = replace(spec, settle_time=1.0)
    rows = [ds.sine_point(act, quick, "stiffness", 2000.0, f) for f in grid[::3]]
    dip = min(range(len(rows)), key=lambda i: rows[i]["gain"])
    assert 0 < dip < len(rows) - 1, [r["gain"] for r in rows]  # a minimum, not an edge


def test_a_phase_crossing_is_printed_only_where_the_phase_crosses():
    f = np.array([1.0, 2.0, 4.0, 8.0])
    smooth = sinestream.phase_crossing(f, np.array([-40.0, -70.0, -100.0, -130.0]), -90.0, 30.0)
    assert "jump" not in smooth and 2.0 < smooth["hz"] < 4.0
    assert math.isclose(math.log(smooth["hz"] / 2.0) / math.log(2.0), 2 / 3)  # in log f
    jump = sinestream.phase_crossing(f, np.array([-10.0, -35.0, -145.0, -170.0]), -90.0, 30.0)
    assert math.isnan(jump["hz"]) and jump["jump"] == [2.0, 4.0, -35.0, -145.0]
    never = sinestream.phase_crossing(f, np.array([-10.0, -20.0, -30.0, -40.0]), -90.0, 30.0)
    assert math.isnan(never["hz"]) and "jump" not in never
    # a jump's bracket is narrowed until it is within the resolution
    spec = ds.Spec.load(amplitudes=[1e-2])
    rows = [{"test": "position", "amplitude": 1e-2, "frequency_hz": fr, "moved": True,
             "phase_deg": ph, "gain_db": 0.0} for fr, ph in ((2.0, -35.0), (4.0, -145.0))]
    (task,) = ds.refinements(spec, rows)
    assert task.args == ("position", 1e-2, math.sqrt(8.0))
    rows[0]["frequency_hz"] = 4.0 / 1.004
    assert ds.refinements(spec, rows) == []


def test_the_gain_variable_pid_lowers_the_threshold(act, spec):
    fixed = ds.threshold(act, spec, "fixed")["threshold_m"]
    variable = ds.threshold(act, spec, "gain_variable")["threshold_m"]
    assert spec.threshold_min < variable < fixed < spec.threshold_max
    # just below its threshold a step only creeps; at it the piston follows
    assert ds.moves(act, spec, fixed, "fixed") and not ds.moves(act, spec, fixed / 1.5, "fixed")


def test_steady_load_error_is_small_with_integral_action(act, spec):
    with_i = ds.accuracy(act, spec)
    p_only = ds.accuracy(replace(act, controller=replace(act.controller, ki=0.0)), spec)
    assert with_i["mean_error_m"] * p_only["mean_error_m"] > 0  # the load pushes both the same way
    assert abs(with_i["mean_error_m"]) < 0.5 * abs(p_only["mean_error_m"])


@pytest.mark.parametrize("overrides, words", [
    ({"frequency_min": 0.0}, "frequency_min=0.0: must be > 0 Hz"),
    ({"amplitudes": [0.06]}, "beyond the stroke"),
    ({"frequency_max": 600.0}, "below half the control rate"),
    ({"amplitude": 0.01}, "unknown datasheet key(s) ['amplitude']"),
])
def test_a_bad_spec_is_refused_naming_it(act, overrides, words):
    with pytest.raises(ValueError) as err:
        ds.Spec.load(**overrides).check(act)
    assert words in str(err.value)


def test_the_loop_margins_say_how_robust_each_law_is(act):
    """The linear loop broken at the voltage: the fixed PID has wide margins; the
    gain-variable law at standstill triples the P gain, so its crossover rises and its
    margins shrink; a P gain far too high makes the loop unstable and is said to be."""
    fixed = linear_loop.margins(act.params, act.controller, act.dt)
    still = linear_loop.margins(act.params, replace(act.controller, mode="gain_variable"), act.dt)
    moving = linear_loop.margins(act.params, replace(act.controller, mode="gain_variable"),
                                 act.dt, at_speed=True)
    assert fixed["stable"] and still["stable"]
    assert moving == fixed  # K_v = 1 at speed
    assert fixed["sensitivity_peak"] < still["sensitivity_peak"] < 2.5
    assert fixed["phase_margin_deg"] > 60 > still["phase_margin_deg"] > 30
    assert fixed["crossover_hz"] < still["crossover_hz"]
    # the sensitivity peak is at least the inverse of either margin's distance to -1
    for m in (fixed, still):
        gm = 10 ** (m["gain_margin_db"] / 20)
        assert m["sensitivity_peak"] >= 1 / (1 - 1 / gm) - 1e-6
        assert m["sensitivity_peak"] >= 1 / (2 * math.sin(math.radians(m["phase_margin_deg"]) / 2)) - 1e-6
    assert not linear_loop.margins(act.params, replace(act.controller, kp=1e6), act.dt)["stable"]
