"""The `eha` command as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

EHA = [str(Path(sys.executable).with_name("eha"))]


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


def test_bad_params_file_is_a_clear_error(tmp_path):
    src = Path(__file__).parents[2] / "config" / "eha.yaml"
    bad = tmp_path / "bad.yaml"
    bad.write_text(src.read_text().replace("bulk_modulus: 7.0e8", "bulk_modulus: -7.0e8"))
    r = run("scenario", "step_load", "--params", str(bad))
    assert r.returncode == 2
    assert "bulk_modulus=-700000000.0: must be > 0" in r.stderr
    assert "Traceback" not in r.stderr
