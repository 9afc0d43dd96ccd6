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

EHA = str(Path(sys.executable).with_name("eha"))


@pytest.mark.slow("an optimisation over closed-loop runs")
def test_tuning_the_step_and_load_lowers_its_objective_and_keeps_the_claims(tmp_path):
    spec = tmp_path / "tune.yaml"
    spec.write_text(yaml.safe_dump({
        "objective": {"step_load": {"itae": 1.0, "load_deviation_m": 1.0, "overshoot_pct": 0.2}},
        "gains": {"kp": [2e4, 1.2e5], "ki": [0.0, 2e5], "kd": [0.0, 2e3]},
        "maxiter": 4, "popsize": 5, "seed": 1}, sort_keys=False))
    tuned = tmp_path / "tuned.yaml"
    r = subprocess.run([EHA, "tune", str(spec), "--out", str(tuned), "--workers", "2"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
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
