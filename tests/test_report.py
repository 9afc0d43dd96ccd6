"""`eha report`: the paper's figures as PNG files from bags; a broken bag is a clear error."""

import subprocess
import sys
from pathlib import Path

from eha_sim.report import make_figures

EHA = str(Path(sys.executable).with_name("eha"))


def test_figures_from_the_reference_bags(tmp_path):
    files = make_figures(tmp_path)
    names = sorted(f.name for f in files)
    assert names == sorted([
        "fig14_position.png", "fig15_pressure_linear.png", "fig16_pressure_with_refeeding.png",
        "fig15_16_pressures_side_by_side.png", "fig17_velocity.png",
        "fig17_velocity_side_by_side.png", "fig19_tracking.png", "fig20_tracking.png",
        "fig19_20_tracking_side_by_side.png"])
    for f in files:
        data = f.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f


def test_a_broken_bag_is_a_clear_error(tmp_path):
    bags = tmp_path / "bags"
    bag = bags / "step_load__nonlinear"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    (bag / "step_load__nonlinear.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 50)
    r = subprocess.run([EHA, "report", "--bags", str(bags), "--out", str(tmp_path / "f")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "not a readable rosbag2 bag" in r.stderr and "Traceback" not in r.stderr
