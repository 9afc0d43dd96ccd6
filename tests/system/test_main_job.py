"""The main job as `make demo` runs it: every scenario over ROS with the nodes as processes,
recorded by bag_recorder, then the paper's figures drawn from those recordings."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import check_metadata
from matplotlib.image import imread
from process_helpers import EHA
from user_files import HOLD

from eha_sim.tools.report import make_figures


@pytest.mark.slow("the main job: nine runs over ROS, three node processes each")
def test_the_scenarios_over_ros_recorded_and_plotted(tmp_path):
    """Slow by nature (about 110 s on 2 cores: eleven runs, each three node processes, DDS
    discovery and the lockstep handshake): it is the README's main job. A stalled recorder or
    probe making simulated time wait is test_nothing_lost's (stopped with SIGSTOP)."""
    bags, figures = tmp_path / "bags", tmp_path / "figures"
    run = subprocess.run([EHA, "ros", "all", "--record", str(bags)], capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    claims = re.findall(r"paper: .*: (holds|DOES NOT HOLD)", run.stdout)
    assert claims == ["holds"] * 8, run.stdout
    ours = re.findall(r"claim: .*: (holds|DOES NOT HOLD)", run.stdout)  # the fault's, the hold's
    assert ours == ["holds"] * 3, run.stdout
    runs = re.findall(r"(\d+) of (\d+) ticks received.*max \|x_ros - x_headless\| = (\S+) m",
                      run.stdout)
    assert len(runs) == 11 and all(got == want and float(d) == 0.0 for got, want, d in runs), runs
    held = re.findall(r"held of the plant's (\d+) ticks: (.*); missing: (.*)", run.stdout)
    assert len(held) == 11 and all(m == "none" for *_, m in held), held
    for ticks, counts, _ in held:  # the probe and each state topic of the bag: every tick
        per_topic = dict(item.rsplit(" ", 1) for item in counts.split(", "))
        assert per_topic["recorder_lost"] == "0" and per_topic.pop("external_force")
        assert int(per_topic.pop("injected_faults")) >= 1  # the ground truth, on each change
        assert set(per_topic.values()) == {ticks, "0"}, per_topic
    recorded = sorted(p for p in bags.iterdir() if (p / "metadata.yaml").exists())
    assert len(recorded) == 11
    for bag in recorded:  # zstd-compressed chunks, as ros2 bag info reads them
        check_metadata(bag, "mcap")

    report = subprocess.run([EHA, "report", "--bags", str(bags), "--out", str(figures)],
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr
    made = [Path(line) for line in report.stdout.split()]
    assert len(made) == 10 and all(p.parent == figures for p in made)
    # the recorded runs are the reference runs: the same figures, pixel for pixel
    reference = {p.name: p for p in make_figures(tmp_path / "reference")}
    for p in made:
        assert np.array_equal(imread(p), imread(reference[p.name])), p.name


def test_eha_ros_runs_a_users_scenarios_file(tmp_path):
    """Other run names, no figure, no claims, a hold: each run over ROS equals its headless run,
    and the hold measures are printed per run."""
    path = tmp_path / "mine.yaml"
    path.write_text(HOLD)
    run = subprocess.run([EHA, "ros", "all", "--scenarios", str(path)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "paper:" not in run.stdout and "claim:" not in run.stdout
    for name in ("fixed", "gain_variable"):
        assert re.search(rf"{name}: load_deviation = \S+ mm; peak_to_peak = ", run.stdout), run.stdout
        assert re.search(rf"{name}: 1001 of 1001 ticks received, .* = 0 m", run.stdout), run.stdout
