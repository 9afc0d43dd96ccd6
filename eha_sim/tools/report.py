"""The paper's figures as PNG files, drawn from the reference bags (`eha report`).

One figure per file, axes labelled with units, and a side-by-side variant of each comparison:
Fig. 14 (position under the step and the load), Figs. 15/16 (pressures of the linear model and
with the refeeding circuit), Fig. 17 (velocity on the 0.075 mm/s ramp), Figs. 19/20 (tracking
and its error without and with the gain-variable PID), and the injected internal leakage of
the fault scenario (position error and motor speed, healthy and leaking).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eha_sim.bags.reference import bags_dir, load_run, load_runs  # noqa: E402
from eha_sim.experiments.closed_loop import Trajectory  # noqa: E402
from eha_sim.experiments.metrics import fault_of  # noqa: E402
from eha_sim.experiments.scenarios import load_scenarios  # noqa: E402


def _pressures(ax, tr: Trajectory, title: str) -> None:
    ax.plot(tr["t"], tr["p1"] / 1e6, label="P1 (chamber 1)")
    ax.plot(tr["t"], tr["p2"] / 1e6, label="P2 (chamber 2)")
    ax.plot(tr["t"], tr["p_acc"] / 1e6, "--", label="P_ac (accumulator / case)")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set(xlabel="time (s)", ylabel="pressure (MPa, absolute)", title=title, xlim=(2.4, 3.0))
    ax.legend(loc="best")


def _position(ax, tr: Trajectory, title: str) -> None:
    ax.plot(tr["t"], tr["setpoint"] * 1e3, "--", label="setpoint")
    ax.plot(tr["t"], tr["position"] * 1e3, label="piston position")
    ax.set(xlabel="time (s)", ylabel="position (mm)", title=title)
    ax.legend(loc="best")


def _tracking(axes, tr: Trajectory, title: str) -> None:
    _position(axes[0], tr, title)
    axes[1].plot(tr["t"], (tr["setpoint"] - tr["position"]) * 1e6, color="C3",
                 label="setpoint - position")
    axes[1].set(xlabel="time (s)", ylabel="tracking error (um)")
    axes[1].legend(loc="best")


def _velocity(ax, tr: Trajectory, title: str, v_ramp: float) -> None:
    ax.plot(tr["t"], tr["velocity"] * 1e3, lw=0.8, label="piston velocity")
    ax.axhline(v_ramp * 1e3, color="k", ls="--", label=f"ramp {v_ramp * 1e3:.3f} mm/s")
    ax.set(xlabel="time (s)", ylabel="velocity (mm/s)", title=title)
    ax.legend(loc="best")


def _fault(axes, runs: dict[str, Trajectory], start: float, title: str) -> None:
    for name, tr in runs.items():
        axes[0].plot(tr["t"], (tr["position"] - tr["setpoint"]) * 1e3, label=name)
        axes[1].plot(tr["t"], tr["motor_speed"], label=name)
    for ax in axes:
        ax.axvline(start, color="k", ls=":", lw=0.8, label="fault starts (ground truth)")
    axes[0].set(xlabel="time (s)", ylabel="position error (mm)", title=title, xlim=(2.0, None),
                ylim=(-0.5, 0.5))
    axes[1].set(xlabel="time (s)", ylabel="motor speed (rad/s)", ylim=(-20, 80))
    for ax in axes:
        ax.legend(loc="upper left")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_figures(out: Path | str, bags: Path | str | None = None) -> list[Path]:
    """Write the figures into `out` from a folder of bags (default: the reference bags)."""
    out, bags = Path(out), Path(bags or bags_dir())
    out.mkdir(parents=True, exist_ok=True)
    files = []
    step = load_run(bags, "step_load", "nonlinear")
    fig, ax = plt.subplots(figsize=(7, 4))
    _position(ax, step, "Fig. 14: 10 mm step, 10 kN load at 2.5 s")
    files.append(_save(fig, out / "fig14_position.png"))

    ref = load_runs(bags, "refeeding", ("linear", "with_refeeding"))
    for key, run, title in (("fig15", "linear", "Fig. 15: conventional linear model"),
                            ("fig16", "with_refeeding", "Fig. 16: with the refeeding circuit")):
        fig, ax = plt.subplots(figsize=(7, 4))
        _pressures(ax, ref[run], title + ", 10 kN load at 2.5 s")
        files.append(_save(fig, out / f"{key}_pressure_{run}.png"))
    fig, axes = plt.subplots(1, 2, figsize=(13, 4), sharey=True)
    _pressures(axes[0], ref["linear"], "Fig. 15: conventional linear model")
    _pressures(axes[1], ref["with_refeeding"], "Fig. 16: with the refeeding circuit")
    files.append(_save(fig, out / "fig15_16_pressures_side_by_side.png"))

    fc = load_runs(bags, "friction_compensation", ("fixed", "gain_variable"))
    fixed, gv = fc["fixed"], fc["gain_variable"]
    v_ramp = load_scenarios()["low_velocity"].metrics["ramp_speed"]
    fig, ax = plt.subplots(figsize=(7, 4))
    _velocity(ax, fixed, "Fig. 17: friction-induced oscillation, fixed PID", v_ramp)
    files.append(_save(fig, out / "fig17_velocity.png"))
    fig, axes = plt.subplots(1, 2, figsize=(13, 4), sharey=True)
    _velocity(axes[0], fixed, "Fig. 17: fixed PID", v_ramp)
    _velocity(axes[1], gv, "gain-variable PID (eq. 11)", v_ramp)
    files.append(_save(fig, out / "fig17_velocity_side_by_side.png"))

    for key, tr, title in (("fig19", fixed, "Fig. 19: without compensation (fixed PID)"),
                           ("fig20", gv, "Fig. 20: with the gain-variable PID")):
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        _tracking(axes, tr, title)
        files.append(_save(fig, out / f"{key}_tracking.png"))
    fig, axes = plt.subplots(2, 2, figsize=(13, 6), sharex=True, sharey="row")
    _tracking(axes[:, 0], fixed, "Fig. 19: fixed PID")
    _tracking(axes[:, 1], gv, "Fig. 20: gain-variable PID")
    files.append(_save(fig, out / "fig19_20_tracking_side_by_side.png"))

    leak = load_runs(bags, "internal_leakage", ("healthy", "leaking"))
    start = fault_of(load_scenarios()["internal_leakage"]).start
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    _fault(axes, leak, start, "Pump internal leakage growing to x10 under the 10 kN load")
    files.append(_save(fig, out / "fault_internal_leakage.png"))
    return files
