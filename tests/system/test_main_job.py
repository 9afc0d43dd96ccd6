"""The main job as `make demo` runs it: every scenario over ROS with the nodes as processes,
recorded by bag_recorder, then the paper's figures drawn from those recordings."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from bag_helpers import check_metadata
from matplotlib.image import imread
from process_helpers import EHA

from eha_sim.tools.report import make_figures

BURN = "while True: pass"


def test_the_scenarios_over_ros_recorded_and_plotted(tmp_path):
    """While two CPU-bound processes compete for the cores: a stalled recorder or probe makes
    simulated time wait, so every tick is still in every bag and the probe."""
    bags, figures = tmp_path / "bags", tmp_path / "figures"
    burners = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(2)]
    try:
        run = subprocess.run([EHA, "ros", "all", "--record", str(bags)], capture_output=True,
                             text=True, timeout=900)
    finally:
        for b in burners:
            b.kill()
            b.wait()
    assert run.returncode == 0, run.stdout + run.stderr
    claims = re.findall(r"paper: .*: (holds|DOES NOT HOLD)", run.stdout)
    assert claims == ["holds"] * 8, run.stdout
    ours = re.findall(r"claim: .*: (holds|DOES NOT HOLD)", run.stdout)  # the fault scenario's
    assert ours == ["holds"] * 2, run.stdout
    runs = re.findall(r"(\d+) of (\d+) ticks received.*max \|x_ros - x_headless\| = (\S+) m",
                      run.stdout)
    assert len(runs) == 9 and all(got == want and float(d) == 0.0 for got, want, d in runs), runs
    held = re.findall(r"held of the plant's (\d+) ticks: (.*); missing: (.*)", run.stdout)
    assert len(held) == 9 and all(m == "none" for *_, m in held), held
    for ticks, counts, _ in held:  # the probe and each state topic of the bag: every tick
        per_topic = dict(item.rsplit(" ", 1) for item in counts.split(", "))
        assert per_topic["recorder_lost"] == "0" and per_topic.pop("external_force")
        assert int(per_topic.pop("injected_faults")) >= 1  # the ground truth, on each change
        assert set(per_topic.values()) == {ticks, "0"}, per_topic
    recorded = sorted(p for p in bags.iterdir() if (p / "metadata.yaml").exists())
    assert len(recorded) == 9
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
