"""Gain tuning: the objective is 1 per weight at the starting gains (alone or over a Monte Carlo
set of plants), better gains score lower, and a bad tune file is refused naming the key."""

from dataclasses import replace

import pytest
import yaml

from eha_sim.experiments.study import StudyError
from eha_sim.experiments.tuning import Objective, Tuning, raw_costs, robustness, start_gains
from eha_sim.model.params import config_dir

START = {"kp": 40000.0, "ki": 20000.0, "kd": 600.0}


def x(t, **gains):
    """The optimiser's vector of gains, in the order of the tune file."""
    return [gains[k] for k in t.gains]


def tuning(tmp_path, **doc):
    body = {"objective": {"step_load": {"itae": 1.0, "load_deviation_m": 0.5}},
            "gains": {"kp": [2e4, 1.2e5], "ki": [0.0, 2e5], "kd": [0.0, 2e3]}, **doc}
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(body))
    (tmp_path / "mc.yaml").write_text((config_dir() / "studies" / "tolerance.yaml").read_text())
    return Tuning.load(path)


def test_the_objective_is_one_per_weight_at_the_start_and_lower_for_stiffer_gains(tmp_path):
    t = tuning(tmp_path)
    f = Objective(t, raw_costs(t, START))
    assert f(x(t, **START)) == pytest.approx(1.5, rel=1e-12)
    # a stiffer PID sags less under the load and recovers sooner
    assert f(x(t, kp=8e4, ki=4e4, kd=1200.0)) < 1.5 < f(x(t, kp=2e4, ki=1e4, kd=300.0))


def test_robust_tuning_averages_over_the_study_s_plants(tmp_path):
    t = tuning(tmp_path, robust={"study": "mc.yaml", "samples": 3})
    assert len(t.plants) == 3 and len({p["bulk_modulus"] for p in t.plants}) == 3
    nominal = raw_costs(tuning(tmp_path), START)
    robust = raw_costs(t, START)
    assert robust.keys() == nominal.keys() and robust != nominal  # the mean over other plants


def test_the_start_is_the_scenario_s_own_gains_inside_the_bounds(tmp_path):
    t = tuning(tmp_path, gains={"kp": [5e4, 1.2e5], "ki": [0.0, 2e5]})
    assert start_gains(t) == {"kp": 5e4, "ki": 2e4}  # kp 40 000 clipped to its bound
    f = Objective(t, raw_costs(t, start_gains(t)))
    assert f(x(t, **start_gains(t))) == pytest.approx(1.5, rel=1e-12)
    pinned = tuning(tmp_path, objective={"low_velocity": {"velocity_std_mps": 1.0}},
                    gains={"kp": [0.0, 1e5], "ki": [0.0, 1e5], "kd": [0.0, 2e3]})
    assert start_gains(pinned) == {"kp": 3000.0, "ki": 3000.0, "kd": 0.0}  # what it sets


@pytest.mark.parametrize("change, words", [
    ({"gains": {"kp": [5e4, 1e4]}}, "gains.kp: must be [low, high] with 0 <= low < high"),
    ({"gains": {"kq": [0, 1]}}, "unknown gains (numeric controller) key(s) ['kq']"),
    ({"objective": {"step_load": {"ripple_pa": 1.0}}},
     "objective.step_load: unknown metric(s) ['ripple_pa']"),
    ({"objective": {"nope": {"itae": 1.0}}}, "objective.nope: must be a scenario of"),
    ({"maxiter": 0}, "maxiter=0: must be a whole number >= 1"),
    ({"speed": 2}, "unknown tune key(s) ['speed']"),
])
def test_a_bad_tune_file_names_the_key_and_the_rule(tmp_path, change, words):
    with pytest.raises(StudyError) as err:
        tuning(tmp_path, **change)
    assert words in str(err.value)


ROBUST = {"hold": {"scenario": "hold", "loads": [-10000.0, 5000.0], "peak_to_peak": 1e-5},
          "margins": {"sensitivity_peak": 2.2, "gain_margin_db": 6.0, "phase_margin_deg": 30.0}}


def test_fragile_gains_cost_a_penalty_and_robust_ones_their_metrics(tmp_path):
    """The default gains keep every bound (margins with both laws, at rest under both loads);
    kp 48 000 raises the gain-variable loop's sensitivity peak at standstill to 2.4 and is
    penalised above any robust candidate, whatever its step-and-load metrics."""
    t = tuning(tmp_path, **ROBUST)
    start = robustness(t, START)
    assert start["broken"] == [] and len(start["holds"]) == 4  # 2 loads x (fixed, gain_variable)
    assert all(h["slips_last"] == 0 and h["peak_to_peak_m"] <= 1e-5 for h in start["holds"])
    assert start["margins"]["gain_variable"]["sensitivity_peak"] == pytest.approx(2.02, abs=0.01)
    fragile = robustness(t, {**START, "kp": 48000.0})
    (broken,) = fragile["broken"]
    assert broken.startswith("gain_variable: sensitivity_peak 2.3") and "(at most 2.2)" in broken
    assert fragile["holds"] == []  # not run once a margin is broken
    f = Objective(t, raw_costs(t, START))
    assert f(x(t, **START)) == pytest.approx(1.5, rel=1e-12)
    assert f(x(t, **{**START, "kp": 48000.0})) >= 1e3 * 1.5


@pytest.mark.parametrize("change, words", [
    ({"hold": {"scenario": "step_load", "loads": [1e3], "peak_to_peak": 1e-5}}, "hold: must be"),
    ({"hold": {"scenario": "hold", "loads": [], "peak_to_peak": 1e-5}}, "hold: must be"),
    ({"margins": {"phase": 30}}, "margins: must map some of ['sensitivity_peak'"),
])
def test_a_bad_robustness_section_is_refused(tmp_path, change, words):
    with pytest.raises(StudyError) as err:
        tuning(tmp_path, **change)
    assert words in str(err.value)


def test_the_margins_bound_every_plant_of_the_robust_set(tmp_path):
    """With `robust:` the margins are those of the worst plant of the set: a bound the
    nominal plant keeps (sensitivity peak 2.016 at standstill) and one plant of the
    tolerance study breaks (2.030, the softest oil) is broken there, and named."""
    margins = {"margins": {"sensitivity_peak": 2.025}}
    nominal = robustness(tuning(tmp_path, **margins), START)
    assert nominal["broken"] == []
    assert nominal["margins"]["gain_variable"]["sensitivity_peak"] == pytest.approx(2.016, abs=1e-3)
    t = tuning(tmp_path, robust={"study": "mc.yaml", "samples": 4}, **margins)
    r = robustness(t, START)
    peaks = [robustness(replace(t, plants=(p,)), START)["margins"]["gain_variable"]["sensitivity_peak"]
             for p in t.plants]
    assert max(peaks) == pytest.approx(2.030, abs=1e-3) and sorted(peaks)[-2] < 2.025
    assert r["margins"]["gain_variable"]["sensitivity_peak"] == max(peaks)
    (broken,) = r["broken"]
    assert broken.startswith("gain_variable: sensitivity_peak 2.03 (at most 2.025) on plant ")
    assert broken.endswith(f"{peaks.index(max(peaks)) + 1} of 4")
