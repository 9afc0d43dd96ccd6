"""The `eha` command as a user runs it."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from user_files import HOLD

EHA = [str(Path(sys.executable).with_name("eha"))]
BAGS = Path(__file__).parents[2] / "bags"


def run(*args):
    return subprocess.run(EHA + list(args), capture_output=True, text=True, timeout=300)


def test_scenario_prints_metrics_and_claims():
    r = run("scenario", "step_load")
    assert r.returncode == 0, r.stderr
    assert "rise_time" in r.stdout and "load_deviation" in r.stdout
    assert r.stdout.count("holds") == 2


def test_scenario_json():
    r = run("scenario", "friction_compensation", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    fc = doc["friction_compensation"]["metrics"]
    assert fc["gain_variable"]["rms_error_m"] < fc["fixed"]["rms_error_m"]


def test_unknown_scenario_is_a_clear_error():
    r = run("scenario", "fig99")
    assert r.returncode == 2 and "unknown scenario" in r.stderr and "step_load" in r.stderr




def test_a_users_scenarios_file_runs_with_its_own_run_names(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(HOLD)
    r = run("scenario", "all", "--scenarios", str(path), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)["hold"]
    assert set(doc["metrics"]) == {"fixed", "gain_variable"} and doc["claims"] == {}
    # held at 0 under the load: the deviation is the load's, and recovered from
    fixed = doc["metrics"]["fixed"]
    assert 0 < fixed["final_error_m"] < fixed["load_deviation_m"] < 5e-3


@pytest.mark.parametrize("edit, words", [
    (lambda s: s.replace("  kind: hold\n", ""), "missing key(s) ['kind']"),
    (lambda s: s.replace("  duration: 1.0", "  duration: -1.0"), "duration=-1.0 must be a number > 0 s"),
    (lambda s: s.replace("  duration: 1.0", "  duraton: 1.0"), "unknown key(s) ['duraton']"),
    (lambda s: s.replace("  load:", "  claims: [settles_fast]\n  load:"), "'settles_fast' must be one of"),
    (lambda s: s.replace("kind: hold", "kind: step_load").replace("settle_time", "settle_band")
     .replace("  load:", "  claims: [settles_before_load]\n  load:"),
     "compares the runs ['nonlinear']; the scenario has ['fixed', 'gain_variable']"),
    (lambda s: s.replace("  load:", "  claims: [refeeding_cuts_ripple]\n  load:"), "is of kind pressure"),
    (lambda s: s.replace("kind: hold", "kind: low_velocity"), "needs metrics.ramp_speed"),
    (lambda s: s.replace("{controller: {mode: fixed}}", "{controler: {}}"), "run fixed: must map"),
])
def test_a_bad_scenarios_file_exits_2_naming_the_key_and_its_rule(tmp_path, edit, words):
    path = tmp_path / "mine.yaml"
    path.write_text(edit(HOLD))
    r = run("scenario", "all", "--scenarios", str(path))
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert str(path) in r.stderr


def test_bad_params_file_is_a_clear_error(tmp_path):
    src = Path(__file__).parents[2] / "config" / "eha.yaml"
    bad = tmp_path / "bad.yaml"
    bad.write_text(src.read_text().replace("bulk_modulus: 7.0e8", "bulk_modulus: -7.0e8"))
    r = run("scenario", "step_load", "--params", str(bad))
    assert r.returncode == 2
    assert "bulk_modulus=-700000000.0: must be > 0" in r.stderr
    assert "Traceback" not in r.stderr


def test_datasheet_writes_its_table_figures_and_summary(tmp_path):
    out = tmp_path / "ds"
    r = run("datasheet", "--out", str(out), "--workers", "2", "--set", "frequencies=3",
            "--set", "amplitudes=[1e-3, 1e-2]", "--set", "frequency_min=1",
            "--set", "frequency_max=20", "--set", "stiffness_frequency_min=1",
            "--set", "hold_loads=[5000]", "--set", "hold_time=6", "--set", "hold_settle_time=3")
    assert r.returncode == 0, r.stderr
    # progress: 2 holds, 2 thresholds, stall, accuracy, rate, 3 + 2 x 3 sines (the resonance
    # lies above 20 Hz), then any sine narrowing a phase jump
    done, total = map(int, re.findall(r"^\[(\d+)/(\d+)\]", r.stdout, re.M)[-1])
    assert done == total >= 16 and "[16/16]" in r.stdout, r.stdout
    assert "stall force: " in r.stdout and "threshold, gain_variable PID: " in r.stdout
    assert "hold, fixed PID, 5 kN: peak-to-peak" in r.stdout
    rows = (out / "response.csv").read_text().splitlines()
    assert len(rows) == 1 + total - 7 and rows[0].startswith("test,amplitude,frequency_hz,gain")
    doc = json.loads((out / "datasheet.json").read_text())
    assert set(doc["summary"]["hold"]) == {"fixed", "gain_variable"}
    assert doc["linear"]["margins"]["fixed"]["stable"]
    assert set(doc["summary"]["position"]) == {"0.001", "0.01"}
    assert doc["summary"]["threshold_gain_variable_m"] < doc["summary"]["threshold_fixed_m"]
    md = (out / "datasheet.md").read_text()
    for name in ("bode.png", "stiffness.png"):
        assert (out / name).stat().st_size > 10_000 and f"({name})" in md
    assert "stall force" in md and "no-load rate limit" in md


def test_a_bad_datasheet_request_exits_2_naming_it(tmp_path):
    for args, words in ((["--set", "frequency_min=-1"], "frequency_min=-1: must be > 0 Hz"),
                        (["--set", "amplitudes=[0.2]"], "beyond the stroke"),
                        (["--set", "bandwidth=3"], "unknown datasheet key(s) ['bandwidth']"),
                        (["--set", "frequencies"], "must be KEY=VALUE")):
        r = run("datasheet", "--out", str(tmp_path / "x"), *args)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()  # refused before anything was written


def test_fit_on_a_bag_writes_a_params_file_the_plant_loads_and_a_figure(tmp_path):
    """The reference bag (of the default plant) cut to its first 3 s, as a user cuts a
    record, fitted from a params file the user edited (viscous friction +30 %, bulk modulus
    -20 %): the fit lands on the default plant, and the load's rate is said as recorded."""
    from bag_helpers import copy_bag

    from eha_sim import load_params

    bag = copy_bag(BAGS / "step_load", tmp_path / "cut", lambda topic, t: t <= 3e9)
    start = tmp_path / "start.yaml"
    text = (Path(__file__).parents[2] / "config" / "eha.yaml").read_text()
    for old, new in (("    viscous_friction: 2000.0", "    viscous_friction: 2600.0"),
                     ("bulk_modulus: 7.0e8", "bulk_modulus: 5.6e8")):
        assert old in text
        text = text.replace(old, new)
    start.write_text(text)
    out, figure = tmp_path / "fitted.yaml", tmp_path / "fit.png"
    r = run("fit", str(bag), "--params", str(start), "--free", "viscous_friction,bulk_modulus",
            "--out", str(out), "--figure", str(figure))
    assert r.returncode == 0, r.stderr
    assert "viscous_friction" in r.stdout and "95 % interval" in r.stdout
    assert "warning: the external force is sampled every 10 ticks (100 Hz)" in r.stdout, r.stdout
    fitted, default = load_params(out), load_params()
    assert abs(fitted.viscous_friction / default.viscous_friction - 1) < 0.01
    assert abs(fitted.bulk_modulus / default.bulk_modulus - 1) < 0.01
    assert fitted.coulomb_friction == default.coulomb_friction  # not freed, not changed
    assert figure.stat().st_size > 10_000


def test_fit_refuses_a_bag_without_what_it_needs_with_exit_2(tmp_path):
    from bag_helpers import copy_bag

    no_voltage = copy_bag(BAGS / "step_load", tmp_path / "nv",
                          lambda topic, t: topic != "/eha/voltage_command")
    r = run("fit", str(no_voltage), "--free", "viscous_friction")
    assert r.returncode == 2 and "no voltage commands" in r.stderr, r.stderr
    short = copy_bag(BAGS / "step_load", tmp_path / "short",  # the states of 0.15 s only
                     lambda topic, t: not (topic == "/eha/joint_states" and t > 0.15e9))
    r = run("fit", str(short), "--free", "viscous_friction")
    assert r.returncode == 2 and "too little of the record remains to fit: 1 segment" in r.stderr, \
        r.stderr
    r = run("fit", str(BAGS / "step_load"), "--free", "no_such_key")
    assert r.returncode == 2 and "not a plant parameter" in r.stderr, r.stderr


def test_eha_ros_says_which_run_lacks_ticks_and_checks_no_claim(monkeypatch, capsys):
    """A probe that matched the plant late holds the run from 3 s on: the run is reported
    incomplete (exit 1, what it got, over what span), its measures and the claims are not computed
    on the rest (before: a numpy error on an empty pre-load window, exit 2)."""
    import eha_sim.tools.ros_run as ros_run
    from eha_sim.experiments import load_scenarios, run_scenario
    from eha_sim.experiments.closed_loop import Trajectory
    from eha_sim.tools.cli import main

    s = load_scenarios()["step_load"]
    tr = run_scenario(s)[s.runs[0].name]
    late = tr["t"] >= 3.0

    def over_ros(s, run, params_file=None, record=None):
        return Trajectory({k: v[late] for k, v in tr.data.items()}), 1.5, {
            "plant": len(tr["t"]), "probe": int(late.sum()), "silent": {}}

    monkeypatch.setattr(ros_run, "run_over_ros", over_ros)
    assert main(["ros", "step_load"]) == 1
    out = capsys.readouterr().out
    assert "2001 of 5001 ticks received (3.000 to 5.000 s)" in out, out
    assert "missing: {'probe': 3000}" in out and "not checked: a run over ROS lacks ticks" in out
    assert "rise_time" not in out and "holds" not in out
