"""Studies: the draws are the seed's, the grids multiply, a failed run is a row, the statistics
give known answers, and a bad study file is refused naming the key and the rule."""

import math

import numpy as np
import pytest
import yaml

from eha_sim.experiments.study import Study, StudyError, run_id, run_one, sensitivity, study_yield
from eha_sim.model.params import config_dir


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    """The step-and-load scenario, shortened to 0.6 s with the load at 0.3 s."""
    doc = yaml.safe_load((config_dir() / "scenarios.yaml").read_text())
    short = doc["step_load"]
    short.update(duration=0.6, load={**short["load"], "start": 0.3})
    path = tmp_path_factory.mktemp("scenarios") / "scenarios.yaml"
    path.write_text(yaml.safe_dump({"step_load": short}))
    return path


def study(tmp_path, scenarios, **doc):
    body = {"scenario": "step_load", "samples": 4, "seed": 3,
            "vary": {"bulk_modulus": {"normal": {"std": 7e7}}},
            "metrics": ["rise_time_s", "load_deviation_m"], **doc}
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(body))
    return Study.load(path, scenarios_file=scenarios)


def test_draws_follow_the_seed_and_the_distributions(tmp_path, scenarios):
    s = study(tmp_path, scenarios, samples=2000, vary={
        "bulk_modulus": {"normal": {"std": 7e7}}, "coulomb_friction": {"uniform": {"pct": 20}}})
    a, b = s.inputs(), s.inputs()
    assert a == b and len(a) == 2000
    beta = np.array([x["bulk_modulus"] for x in a])
    fc = np.array([x["coulomb_friction"] for x in a])
    assert abs(beta.mean() - 7e8) < 4 * 7e7 / math.sqrt(2000) and abs(beta.std() / 7e7 - 1) < 0.06
    assert fc.min() >= 240.0 and fc.max() <= 360.0 and abs(fc.mean() - 300.0) < 3.0
    other = study(tmp_path, scenarios, seed=4, vary={"bulk_modulus": {"normal": {"std": 7e7}}})
    assert other.inputs()[0] != s.inputs()[0]


def test_grids_multiply_and_each_point_gets_its_samples(tmp_path, scenarios):
    s = study(tmp_path, scenarios, samples=3, vary={
        "kp": {"grid": [3e4, 4e4]}, "ki": {"grid": [1e4, 2e4, 3e4]},
        "coulomb_friction": {"uniform": {"pct": 10}}})
    inputs = s.inputs()
    assert len(inputs) == 2 * 3 * 3
    grid_only = study(tmp_path, scenarios, samples=3, vary={"kp": {"grid": [3e4, 4e4]}})
    keys = {run_id(grid_only, i, x) for i, x in enumerate(grid_only.inputs())}
    assert len(keys) == 6  # equal inputs, distinct runs: none collapses into another
    assert sorted({(x["kp"], x["ki"]) for x in inputs}) == [
        (kp, ki) for kp in (3e4, 4e4) for ki in (1e4, 2e4, 3e4)]


def test_a_run_the_model_refuses_is_a_row_with_its_error(tmp_path, scenarios):
    s = study(tmp_path, scenarios, vary={"static_friction": {"grid": [600.0, 100.0]}})
    ok, bad = (run_one(s, i, x) for i, x in enumerate(s.inputs()[::4]))
    assert ok["status"] == "ok" and ok["rise_time_s"] > 0
    assert bad["status"].startswith("error:") and "static_friction" in bad["status"]
    assert math.isnan(bad["rise_time_s"]) and bad["run_id"] != ok["run_id"]


def test_statistics_give_known_answers(tmp_path, scenarios):
    # the relief valves never open in this run, so their flow gain cannot matter; the bulk
    # modulus sets the sag under the load
    s = study(tmp_path, scenarios, samples=12, vary={
        "bulk_modulus": {"uniform": {"pct": 30}}, "relief_flow_gain": {"uniform": {"pct": 50}}},
        specs={"load_deviation_m": {"max": 1.0}, "rise_time_s": {"min": 0.0}})
    rows = [run_one(s, i, x) for i, x in enumerate(s.inputs())]
    ranking = sensitivity(rows, list(s.vary), s.metrics)["load_deviation_m"]
    assert ranking[0][0] == "bulk_modulus" and ranking[0][1] < -0.9  # stiffer oil, less sag
    assert ranking[-1][0] == "relief_flow_gain"
    assert study_yield(rows, s.specs) == 1.0  # a spec every run meets
    tight = {"load_deviation_m": (0.0, float(np.median([r["load_deviation_m"] for r in rows])))}
    assert study_yield(rows, tight) == 0.5
    assert study_yield(rows + [{**rows[0], "status": "error: x"}], s.specs) == 12 / 13


@pytest.mark.parametrize("change, words", [
    ({"samples": 0}, "samples=0: must be a whole number >= 1"),
    ({"vary": {"bulk_modulus": {"normal": {"std": -1.0}}}},
     "vary.bulk_modulus.normal: must be {std: a number >= 0}"),
    ({"vary": {"bulk_modulous": {"normal": {"std": 1.0}}}},
     "unknown vary (numeric plant or controller) key(s) ['bulk_modulous']"),
    ({"colour": "red"}, "unknown study key(s) ['colour']"),
    ({"metrics": ["ripple_pa"]}, "must be a list of step_load metrics"),
    ({"specs": {"rise_time_s": {"below": 1}}}, "specs.rise_time_s: must be {min: N}, {max: N} or both"),
    ({"scenario": "nope"}, "scenario='nope': must be one of ['step_load']"),
    ({"specs": {"rise_time_s": {"min": 3e-3, "max": 1e-3}}},
     "specs.rise_time_s: min=0.003 must not exceed max=0.001"),
    ({"vary": {"bulk_modulus": {"uniform": {"pct": 150}}}},
     "vary.bulk_modulus.uniform: pct=150 must be below 100"),
    ({"vary": {"bulk_modulus": {"normal": {"std": 3e8}}}},
     "vary.bulk_modulus.normal: std=300000000.0 must be at most a third of the base value 7e+08"),
])
def test_a_bad_study_file_names_the_key_and_the_rule(tmp_path, scenarios, change, words):
    with pytest.raises(StudyError) as err:
        study(tmp_path, scenarios, **change)
    assert words in str(err.value)


def test_numbers_are_read_as_ros_reads_them(tmp_path, scenarios):
    path = tmp_path / "plain.yaml"  # 7e7 is a float to rclpy, a string to plain YAML 1.1
    path.write_text("scenario: step_load\nsamples: 2\nvary: {bulk_modulus: {normal: {std: 7e7}}}\n"
                    "metrics: [rise_time_s]\n")
    assert Study.load(path, scenarios_file=scenarios).vary["bulk_modulus"].std == 7e7


def test_a_study_on_the_default_params_file_runs_anew_once_it_is_edited(tmp_path, scenarios,
                                                                         monkeypatch):
    """Without --params the run ids cover config/eha.yaml as it is: a user's edit between two
    runs of the same study on the same --out is not answered with the old rows."""
    import shutil

    import eha_sim.experiments.study as study_module

    conf = tmp_path / "config"
    conf.mkdir()
    shutil.copy(config_dir() / "eha.yaml", conf)
    monkeypatch.setattr(study_module, "config_dir", lambda: conf)
    s = study(tmp_path, scenarios)
    ids = [run_id(s, i, x) for i, x in enumerate(s.inputs())]
    assert ids == [run_id(s, i, x) for i, x in enumerate(s.inputs())]  # the same file: kept
    text = (conf / "eha.yaml").read_text()
    (conf / "eha.yaml").write_text(text.replace("kp: 40000.0", "kp: 41000.0", 1))
    assert not set(ids) & {run_id(s, i, x) for i, x in enumerate(s.inputs())}


def test_histogram_bins_give_each_level_of_a_quantised_metric_its_own_bar():
    """A rise time counted in 1 ms ticks (3 levels) gets one bin centred on each level, a
    constant metric one bin around it, a spread metric 30 equal bins over its range."""
    from eha_sim.tools.study import BINS, bins

    ticks = [0.052] * 98 + [0.053, 0.055]
    edges = bins(ticks)
    counts, _ = np.histogram(ticks, edges)
    assert list(counts) == [98, 1, 1]
    assert all(edges[i] < level < edges[i + 1] for i, level in enumerate((0.052, 0.053, 0.055)))
    one = bins([2.0] * 5)
    assert len(one) == 2 and one[0] < 2.0 < one[1]
    spread = bins(list(np.linspace(0.0, 1.0, 100)))
    assert len(spread) == BINS + 1 and spread[0] == 0.0 and spread[-1] == 1.0
