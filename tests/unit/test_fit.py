"""Parameter estimation on a headless ground truth: a plant with changed parameters, noisy
measurements, and the fit started from the default file."""

import numpy as np
import pytest
from fit_helpers import holds

from eha_sim.experiments.fit import (
    FitError,
    Record,
    Replay,
    cliff_segments,
    excitation,
    fit,
    synthetic_record,
)
from eha_sim.experiments.profiles import Profile
from eha_sim.tools.bench import FIT_CHANGES, FIT_NOISE

CHANGES, NOISE = FIT_CHANGES, FIT_NOISE  # the benchmark's ground truth


def recorded(params, duration=3.0, seed=4):
    """Steps of +/-3 mm every 0.5 s on a 4 mm sine at 0.8 Hz (slow and fast strokes), a 10 kN
    load step halfway, measured with noise."""
    return synthetic_record(params, excitation, Profile(kind="step", start=duration / 2,
                                                        value=1e4), duration, NOISE, seed)


@pytest.fixture(scope="module")
def truth(params):
    return params.with_(**{k: getattr(params, k) * f for k, f in CHANGES.items()})


@pytest.fixture(scope="module")
def fitted(params, truth):
    return fit(recorded(truth, duration=2.0), params, list(CHANGES), sigma=NOISE)


def test_the_changed_parameters_are_recovered_within_3_percent_and_their_intervals(fitted, truth):
    """(On 2 s records of four noise seeds the estimates were within 0.33 % and all 16
    intervals held the true value; this is one of them.)"""
    result = fitted
    for e in result.estimates:
        true = getattr(truth, e.key)
        assert e.value == pytest.approx(true, rel=0.03, abs=0), e
        assert holds(e.low, e.high, true), e
        assert e.identifiable and e.high - e.low < 0.02 * true, e
    assert not result.warnings


def test_the_fitted_plant_reproduces_the_record_within_the_noise(fitted):
    result = fitted
    for name, sigma in NOISE.items():
        assert result.rms_after[name] < 1.5 * sigma, (name, result.rms_after)
        assert result.rms_after[name] <= result.rms_before[name]
    assert result.rms_before["position"] > 2 * NOISE["position"]  # the start was wrong


def test_a_parameter_the_run_does_not_reach_is_flagged_not_identifiable(params, truth):
    result = fit(recorded(truth, duration=0.6), params, ["viscous_friction", "end_stop_stiffness"],
                 sigma=NOISE)
    estimates = {e.key: e for e in result.estimates}
    stop = estimates["end_stop_stiffness"]
    assert not stop.identifiable and "not identifiable" in stop.note
    assert estimates["viscous_friction"].identifiable  # what the run reaches is
    assert any(w.startswith("end_stop_stiffness") for w in result.warnings)


@pytest.mark.parametrize("drop, words", [("voltage", "no voltage"), ("position", "no position")])
def test_a_record_without_what_the_fit_needs_is_refused_by_name(params, drop, words):
    data = {"t": np.arange(10) * 1e-3, "voltage": np.zeros(10), "position": np.zeros(10)}
    del data[drop]
    with pytest.raises(FitError, match=words):
        Record.from_columns(data)


def held(n: int, samples_ns) -> dict:
    """Columns of n ticks of 1 ms whose load is sampled at the stamps `samples_ns` (held from
    each), with the age of the sample each tick holds, as bags.reference gives them."""
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    samples = np.asarray(samples_ns, dtype=np.int64)
    at = np.searchsorted(samples, t_ns, side="right") - 1
    age = np.where(at >= 0, t_ns - samples[np.maximum(at, 0)], -1)
    return {"t": t_ns * 1e-9, "t_ns": t_ns, "voltage": np.zeros(n), "position": np.zeros(n),
            "force": np.zeros(n), "force_age_ns": age}


@pytest.mark.parametrize("samples_ns, every", [
    (np.arange(0, 1000) * 1_000_000, 1),  # at the tick rate
    (np.delete(np.arange(0, 1000) * 1_000_000, 500), 1),  # one sample lost
    (np.arange(0, 100) * 10_000_000 + 600_000, 10),  # 100 Hz, 0.6 ms off the tick grid
    (np.r_[0, np.arange(5, 100) * 10_000_000], 10),  # 100 Hz, samples 2-5 lost at the start
    (np.arange(0, 100) * 10_000_000 + np.tile([-50_000, 50_000], 50), 10),  # jitter
])
def test_the_load_s_sample_rate_is_the_median_interval_of_its_stamps(samples_ns, every):
    assert Record.from_columns(held(1000, samples_ns)).force_every == every


def test_a_record_whose_force_is_applied_everywhere_holds_no_sample():
    data = held(100, np.arange(0, 10) * 10_000_000)
    data.update(applied_voltage=np.zeros(100), applied_force=np.zeros(100))
    assert Record.from_columns(data).force_every == 1


def test_a_gap_in_the_ticks_is_refused_with_its_time():
    t = np.delete(np.arange(20) * 1e-3, 7)
    with pytest.raises(FitError, match=r"not evenly spaced.*t=0.006"):
        Record.from_columns({"t": t, "voltage": np.zeros(19), "position": np.zeros(19)})


def test_a_sensor_dropout_is_left_out_of_that_signal_only(params):
    """A bag read back with a dropout has NaN where the plant sent nothing (bags/reference.py):
    those ticks are not compared for that signal, the others are, and no segment starts there."""
    p1 = np.full(300, 1e6)
    p1[120:150] = np.nan
    record = Record.from_columns({"t": np.arange(300) * 1e-3, "voltage": np.zeros(300),
                                  "position": np.zeros(300), "p1": p1})
    assert record.lacking() == {"state": 0, "command": 0, "dropout": 30}
    replay = Replay(record, params, ["viscous_friction"], segment=0.1, settle=0.01)
    rows = replay.rows()
    out = set(range(120, 150))
    assert not out & set(rows["p1"]) and out <= set(rows["position"])
    assert len(rows["p1"]) == len(rows["position"]) - 30
    assert all(np.isfinite(p1[a]) for a, _ in replay.segments)


@pytest.mark.parametrize("free, words", [(["no_such_key"], "not a plant parameter"),
                                         (["friction_model"], "not a number to fit"),
                                         ([], "at least one"),
                                         (["bulk_modulus", "bulk_modulus"], "named twice")])
def test_a_bad_free_list_is_refused_by_name(params, free, words):
    data = {"t": np.arange(300) * 1e-3, "voltage": np.zeros(300), "position": np.zeros(300)}
    with pytest.raises(FitError, match=words):
        fit(Record.from_columns(data), params, free)


def test_a_derivative_that_jumps_with_the_step_s_sign_is_a_cliff():
    """Four segments of 50 rows: a smooth one (the two one-sided changes differ to the step's
    size), one where the step ahead flips a slip (a jump of the size of the change itself), one
    the parameter hardly moves (the integrator's noise on both sides, 1e-9 of the others), and
    a smooth one with a curvature of 10 % over the step: only the jump is a cliff."""
    rng = np.random.default_rng(0)
    segment = np.repeat(np.arange(4), 50)
    behind = np.concatenate([rng.normal(1.0, 0.3, 50), rng.normal(1.0, 0.3, 50),
                             rng.normal(0.0, 1e-9, 50), rng.normal(1.0, 0.3, 50)])
    ahead = behind * (1 + 1e-3)
    ahead[50:100] += rng.normal(0.0, 1.0, 50)  # the slip
    ahead[100:150] = rng.normal(0.0, 1e-9, 50)
    ahead[150:] = behind[150:] * 1.1
    assert list(cliff_segments(ahead, behind, segment, 4)) == [1]
