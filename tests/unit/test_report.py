"""`eha report`: the paper's figures as PNG files from bags; a broken bag is a clear error."""

import re
import subprocess

from process_helpers import EHA

from eha_sim.bags.reference import bags_dir
from eha_sim.tools import report
from eha_sim.tools.report import make_figures


def test_figures_from_the_reference_bags_each_axis_with_a_unit_each_plot_a_legend(tmp_path, monkeypatch):
    seen = {}
    save = report._save

    def inspect(fig, path):
        seen[path.name] = [(ax.get_xlabel(), ax.get_ylabel(), ax.get_legend()) for ax in fig.axes]
        return save(fig, path)

    monkeypatch.setattr(report, "_save", inspect)
    files = make_figures(tmp_path)
    names = sorted(f.name for f in files)
    assert names == sorted(seen) == sorted([
        "fig14_position.png", "fig15_pressure_linear.png", "fig16_pressure_with_refeeding.png",
        "fig15_16_pressures_side_by_side.png", "fig17_velocity.png",
        "fig17_velocity_side_by_side.png", "fig19_tracking.png", "fig20_tracking.png",
        "fig19_20_tracking_side_by_side.png", "fault_internal_leakage.png"])
    for f in files:
        data = f.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f
    unit = re.compile(r"\((s|mm|um|mm/s|rad/s|MPa, absolute)\)$")
    for name, axes in seen.items():
        two = name.startswith(("fig19", "fig20", "fault"))
        assert len(axes) == (2 if two else 1) * (2 if "side_by_side" in name else 1), name
        for xlabel, ylabel, legend in axes:
            assert unit.search(xlabel) and unit.search(ylabel), (name, xlabel, ylabel)
            assert legend is not None and legend.get_texts(), name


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


def test_report_draws_into_the_users_folder_not_the_projects(tmp_path):
    """Without --out the figures go to ./figures, never over the project's docs/figures."""
    before = {p.name: p.stat().st_mtime_ns for p in (bags_dir().parent / "docs" / "figures").iterdir()}
    r = subprocess.run([EHA, "report"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(before)
    after = {p.name: p.stat().st_mtime_ns for p in (bags_dir().parent / "docs" / "figures").iterdir()}
    assert after == before
