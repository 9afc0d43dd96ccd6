"""`eha tune` as a user runs it: the step and the load tuned on a local Dask cluster lowers the
objective below the default gains', the paper's claims hold with the tuned gains, and the
params file it writes is one the controller node loads as it is."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from ros_helpers import ros_context

from eha_controller.controller_node import ControllerNode
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.params import config_dir, write_ros_file

EHA = str(Path(sys.executable).with_name("eha"))


def tune(tmp_path, out, *args, maxiter: int = 3) -> subprocess.CompletedProcess:
    """eha tune on the example's objective and bounds, the hold under 5 kN only (each candidate
    runs every hold: the example's three loads would triple the test's time)."""
    doc = yaml.safe_load((config_dir() / "studies" / "tune_step_load.yaml").read_text())
    doc["hold"]["loads"] = [5000.0]
    spec = tmp_path / "tune.yaml"
    spec.write_text(yaml.safe_dump({**doc, "maxiter": maxiter, "popsize": 5, "seed": 1},
                                   sort_keys=False))
    return subprocess.run([EHA, "tune", str(spec), "--out", str(out), "--workers", "2", *args],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow("an optimisation over closed-loop runs")
def test_a_fragile_start_is_repaired_or_refused(tmp_path):
    """From kp 60 000 (the gain-variable loop's sensitivity peak at standstill 3.2, over the
    bound of 2.2) the tuner returns gains that keep every bound, or writes nothing."""
    fragile = tmp_path / "fragile.yaml"
    write_ros_file(None, fragile, "eha_controller", {"kp": 60000.0}, "a fragile start")
    tuned = tmp_path / "tuned.yaml"
    r = tune(tmp_path, tuned, "--params", str(fragile), maxiter=1)
    start = next(ln for ln in r.stdout.splitlines() if ln.startswith("start: "))
    assert "BREAKS gain_variable: sensitivity_peak" in start, r.stdout
    if r.returncode == 0:  # repaired
        after = next(ln for ln in r.stdout.splitlines() if ln.startswith("tuned: "))
        assert "BREAKS" not in after and tuned.exists(), r.stdout
        assert controller_config({}, tuned).kp < 60000.0
    else:  # refused
        assert r.returncode == 1 and "refused" in r.stderr and not tuned.exists(), r.stderr


@pytest.mark.slow("an optimisation over closed-loop runs")
def test_tuning_the_step_and_load_lowers_its_objective_and_keeps_the_claims(tmp_path):
    tuned = tmp_path / "tuned.yaml"
    r = tune(tmp_path, tuned)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "BREAKS" not in r.stdout, r.stdout  # the start and the tuned gains keep every bound
    assert "start: fixed: sensitivity peak 1.33" in r.stdout and "\ntuned: fixed: " in r.stdout
    before, after = map(float, re.search(r"objective ([\d.]+) -> ([\d.]+)", r.stdout).groups())
    assert before == pytest.approx(2.2) and after < before
    assert r.stdout.count(": holds") == 2  # the paper's claims, from the written file
    cfg = controller_config({}, tuned)
    assert (cfg.kp, cfg.ki, cfg.kd) != (40000.0, 20000.0, 600.0)
    with ros_context() as (ctx, _):  # the controller node on the written file, as it is
        node = ControllerNode(context=ctx, cli_args=["--ros-args", "--params-file", str(tuned)])
        got = {k: node.get_parameter(k).value for k in ("kp", "ki", "kd", "mode")}
        node.destroy_node()
    assert got == {"kp": cfg.kp, "ki": cfg.ki, "kd": cfg.kd, "mode": "fixed"}
