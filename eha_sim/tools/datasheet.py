"""`eha datasheet`: the actuator's datasheet, its measurements run in parallel, written out.

Runs every task of `experiments.datasheet` in worker processes (one per core), prints each as
it finishes, then narrows each phase jump across -90 deg (`refinements`, a round at a time),
adds the linear model's analytic responses and margins, and writes into the output folder:
response.csv (one row per measured point, with the linear model's value beside it),
datasheet.json (the settings, the actuator, the summary), bode.png, stiffness.png and
datasheet.md (the one-page summary with every figure and number).
"""

from __future__ import annotations

import contextlib
import csv
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, replace
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eha_sim.experiments import linear_loop, sinestream  # noqa: E402
from eha_sim.experiments.datasheet import (  # noqa: E402
    Actuator,
    Spec,
    refinements,
    summary,
    tasks,
)
from eha_sim.tools.jsonfile import write_json  # noqa: E402

CURVE_POINTS = 200  # of each analytic curve
COLUMNS = ("test", "amplitude", "frequency_hz", "gain", "gain_db", "phase_deg", "distortion",
           "peak_velocity_mps", "moved", "linear_gain", "linear_gain_db", "linear_phase_deg")


def _label(row: dict) -> str:
    """One progress line per finished measurement."""
    test = row["test"]
    if test in ("position", "stiffness"):
        head = (f"position {row['amplitude'] * 1e3:g} mm " if test == "position" else
                f"stiffness {row['amplitude']:g} N ")
        gain = f"{row['gain_db']:.2f} dB" if test == "position" else f"{row['gain']:.3g} N/m"
        return (head + f"{row['frequency_hz']:.3g} Hz: " + gain
                + (f", {row['phase_deg']:.1f} deg" if row["moved"] else ", no motion"))
    if test == "threshold":
        return f"threshold, {row['mode']} PID: {row['threshold_m'] * 1e6:.3g} um"
    if test == "hold":
        return (f"hold, {row['mode']} PID, {row['load_n'] / 1e3:g} kN: peak-to-peak "
                f"{row['peak_to_peak_m'] * 1e6:.3g} um, {row['slips_last']} slips at the end")
    if test == "rate_limit":
        return f"no-load rate limit: {row['rate_limit_mps'] * 1e3:.1f} mm/s"
    if test == "stall_force":
        return (f"stall force: {row['stall_force_n'] / 1e3:.2f} kN (the limits allow "
                f"{row['expected_n'] / 1e3:.2f} kN)")
    return f"error under {row['load_n'] / 1e3:g} kN: {row['mean_error_m'] * 1e6:.3g} um"


def measure(act: Actuator, spec: Spec, workers: int | None = None, echo=print) -> list[dict]:
    """Every task's row, in parallel over `workers` processes (default: one per core), then
    the refinements of the phase jumps, a round at a time until none is left."""
    workers = workers or os.cpu_count() or 1
    rows: list[dict] = []
    todo, total = tasks(spec, act), 0
    ctx = multiprocessing.get_context("spawn")  # no fork of a caller's threads
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(ProcessPoolExecutor(workers, mp_context=ctx)) if workers > 1 else None
        while todo:
            total += len(todo)
            done = (as_completed([pool.submit(t, act, spec) for t in todo]) if pool else
                    (t(act, spec) for t in todo))
            for row in done:
                rows.append(row.result() if pool else row)
                echo(f"[{len(rows)}/{total}] {_label(rows[-1])}", flush=True)
            todo = refinements(spec, rows)
    return rows


def linear_curves(act: Actuator, spec: Spec) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The linear model's analytic responses on dense grids, for the figures and its -3 dB
    and -90 deg frequencies."""
    out = {}
    for name, low in (("position", spec.frequency_min), ("stiffness", spec.stiffness_frequency_min)):
        f = np.geomspace(low, spec.frequency_max, CURVE_POINTS)
        out[name] = (f, linear_loop.responses(act.params, act.controller, act.dt, f)[name])
    return out


def _with_linear(act: Actuator, rows: list[dict]) -> list[dict]:
    """The rows of the sine points with the linear model's response at the same frequency."""
    sines = [r for r in rows if r["test"] in ("position", "stiffness")]
    exact = linear_loop.responses(act.params, act.controller, act.dt,
                                  [r["frequency_hz"] for r in sines])
    for k, r in enumerate(sines):
        h = exact[r["test"]][k]
        r.update(linear_gain=abs(h), linear_gain_db=float(sinestream.db(h)),
                 linear_phase_deg=math.degrees(math.atan2(h.imag, h.real)))
    return sorted(sines, key=lambda r: (r["test"], r["amplitude"], r["frequency_hz"]))


def linear_summary(act: Actuator, curves, sines: list[dict]) -> dict:
    """The linear model's bandwidth, -90 deg frequency and peak (dense curves), its stiffness
    minimum at the frequencies the nonlinear one was measured at, its resonance pole, and the
    loop's margins at standstill and at speed (the same for the fixed PID)."""
    f, h = curves["position"]
    g, ph = sinestream.db(h), sinestream.phase_deg(h)
    stiff = [r for r in sines if r["test"] == "stiffness"]
    low = min(stiff, key=lambda r: r["linear_gain"])
    return {"bandwidth_3db_hz": sinestream.crossing(f, g, -3.0),
            "phase_90_hz": sinestream.crossing(f, ph, -90.0), "peak_db": float(g.max()),
            "peak_hz": float(f[np.argmax(g)]), "stiffness_minimum_npm": low["linear_gain"],
            "stiffness_minimum_hz": low["frequency_hz"],
            "resonance": linear_loop.resonance(act.params, act.controller, act.dt),
            "margins": margins(act)}


def margins(act: Actuator) -> dict[str, dict]:
    """The loop's margins with the fixed PID and with the gain-variable law at standstill
    (K_v = 1 + K_1) and at speed (K_v = 1), on the params file's gains."""
    laws = linear_loop.law_margins(act.params, act.controller, act.dt)
    return {"fixed": laws["fixed"], "gain_variable_standstill": laws["gain_variable"],
            "gain_variable_at_speed": linear_loop.margins(
                act.params, replace(act.controller, mode="gain_variable"), act.dt, at_speed=True)}


def _measured(ax_gain, ax_phase, pts: list[dict], key: str, label: str, loglog: bool) -> None:
    """Gain of every point (hollow where the piston did not move), phase where it moved."""
    f = np.array([r["frequency_hz"] for r in pts])
    g = np.array([r[key] for r in pts])
    moved = np.array([r["moved"] for r in pts])
    plot = ax_gain.loglog if loglog else ax_gain.semilogx
    line, = plot(f, g, "o-", ms=3, label=label)
    plot(f[~moved], g[~moved], "o", ms=5, mfc="white", color=line.get_color())
    ph = sinestream.unwrapped_deg([r["phase_deg"] for r in pts if r["moved"]])  # as summary()
    ax_phase.semilogx(f[moved], ph, "o-", ms=3, color=line.get_color(), label=label)


def _save(fig, path: Path, legend: str) -> None:
    """Grids on both axes, the legend on the upper one, the PNG written."""
    for ax in fig.axes:
        ax.grid(True, which="both", lw=0.3)
    fig.axes[0].legend(loc=legend, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bode_figure(path: Path, sines: list[dict], curves, stroke: float) -> None:
    fig, (ax_g, ax_p) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    f, h = curves["position"]
    ax_g.semilogx(f, sinestream.db(h), "k--", label="linear model (analytic)")
    ax_p.semilogx(f, sinestream.phase_deg(h), "k--", label="linear model (analytic)")
    for amp in sorted({r["amplitude"] for r in sines if r["test"] == "position"}):
        pts = [r for r in sines if r["test"] == "position" and r["amplitude"] == amp]
        _measured(ax_g, ax_p, pts, "gain_db",
                  f"nonlinear, {amp * 1e3:g} mm ({100 * amp / stroke:g} % of stroke)", False)
    ax_g.axhline(-3.0, color="0.6", lw=0.8)
    ax_p.axhline(-90.0, color="0.6", lw=0.8)
    ax_g.set(ylabel="gain x / x_set (dB)",
             title="Frequency response, setpoint to position (hollow: no motion)",
             ylim=(max(-80, ax_g.get_ylim()[0]), 6))
    ax_p.set(xlabel="frequency (Hz)", ylabel="phase (deg)", ylim=(-540, 45))
    _save(fig, path, legend="lower left")


def stiffness_figure(path: Path, sines: list[dict], curves) -> None:
    fig, (ax_k, ax_p) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    f, k = curves["stiffness"]
    ax_k.loglog(f, np.abs(k), "k--", label="linear model (analytic)")
    ax_p.semilogx(f, sinestream.phase_deg(k), "k--", label="linear model (analytic)")
    pts = [r for r in sines if r["test"] == "stiffness"]
    if pts:
        _measured(ax_k, ax_p, pts, "gain", f"nonlinear, force amplitude {pts[0]['amplitude']:g} N",
                  True)
    ax_k.set(ylabel="|-F_ex / x| (N/m)", title="Dynamic stiffness, setpoint held")
    ax_p.set(xlabel="frequency (Hz)", ylabel="phase (deg)")
    _save(fig, path, legend="best")


def _mm(x: float) -> str:
    return f"{x * 1e3:.4g} mm"


def _hz(x: float) -> str:
    return f"{x:.3g} Hz" if math.isfinite(x) else "not in the range"


def _phase_90(v: dict) -> str:
    """The -90 deg frequency, or why there is none."""
    if v.get("phase_90_jump"):
        f0, f1, p0, p1 = v["phase_90_jump"]
        return f"not crossed: jumps from {p0:.0f} to {p1:.0f} deg between {f0:.4g} and {f1:.4g} Hz"
    return _hz(v["phase_90_hz"]) if math.isfinite(v["phase_90_hz"]) else "not crossed"


def _holds(s: dict) -> list[str]:
    lines = ["| controller | load | peak-to-peak after settling | slips at the end | error at the end |",
             "|---|---|---|---|---|"]
    for mode, rows in s["hold"].items():
        for r in rows:
            lines.append(f"| {mode} | {r['load_n'] / 1e3:g} kN | {r['peak_to_peak_m'] * 1e6:.3g} um | "
                         f"{r['slips_last']} | {r['final_error_m'] * 1e6:.3g} um |")
    return lines


def _margins(lin: dict) -> list[str]:
    lines = ["| linear loop | gain margin | phase margin | sensitivity peak | crossover |",
             "|---|---|---|---|---|"]
    for where, m in lin["margins"].items():
        name = where.replace("gain_variable_", "gain-variable, ").replace("_", " ")
        lines.append(f"| {name} | {m['gain_margin_db']:.1f} dB | "
                     f"{m['phase_margin_deg']:.0f} deg | {m['sensitivity_peak']:.2f} | "
                     f"{m['crossover_hz']:.3g} Hz |")
    return lines


def markdown(act: Actuator, spec: Spec, result: dict) -> str:
    s, lin = result["summary"], result["linear"]
    cfg = act.controller
    lines = [
        "# EHA datasheet", "",
        f"Closed loop: the nonlinear plant of `{result['params_file']}` with the {cfg.mode} PID "
        f"(kp {cfg.kp:g} V/m, ki {cfg.ki:g} V/(m s), kd {cfg.kd:g} V s/m"
        + (f", K_1 {cfg.gain_k1:g}, T {cfg.gain_t:g} s/m" if cfg.mode == "gain_variable" else "")
        + f") at {1 / act.dt:g} Hz. Measured by `eha datasheet` in {result['wall_s']:.1f} s.", "",
        "## Frequency response, setpoint to position", "", "![Bode](bode.png)", "",
        "| amplitude | -3 dB bandwidth | -90 deg frequency | peak gain |", "|---|---|---|---|"]
    for amp, v in s["position"].items():
        lines.append(f"| {_mm(float(amp))} ({100 * float(amp) / act.params.stroke:g} % of stroke) | "
                     f"{_hz(v['bandwidth_3db_hz'])} | {_phase_90(v)} | "
                     f"{v['peak_db']:+.2f} dB at {v['peak_hz']:.3g} Hz |")
    lines.append(f"| linear model (analytic) | {_hz(lin['bandwidth_3db_hz'])} | "
                 f"{_hz(lin['phase_90_hz'])} | {lin['peak_db']:+.2f} dB at {lin['peak_hz']:.3g} Hz |")
    st, res = s["stiffness"], lin["resonance"]
    lines += ["", "## Dynamic stiffness", "", "![Stiffness](stiffness.png)", "",
              f"Force amplitude {st['amplitude_n']:g} N. |-F_ex / x| = {st['at_lowest_npm']:.3g} N/m "
              f"at {st['lowest_hz']:.3g} Hz (rising as the frequency falls: the integral action); "
              f"minimum {st['minimum_npm']:.3g} N/m at {st['minimum_hz']:.4g} Hz, the linear model's "
              f"{lin['stiffness_minimum_npm']:.3g} N/m at {lin['stiffness_minimum_hz']:.4g} Hz, "
              f"both measured at the same frequencies ({spec.resolution:.1%} apart within "
              f"{spec.resonance_span:.0%} of the linear loop's resonance pole, "
              f"{res['frequency_hz']:.4g} Hz, damping ratio {res['damping_ratio']:.3f}).",
              "", "## Holding a steady load", "",
              f"Setpoint 0, the load from 0.1 s, {spec.hold_time:g} s: peak-to-peak of the position "
              f"from {spec.hold_settle_time:g} s on, slips (|v| up through "
              f"{spec.hold_slip_speed * 1e3:g} mm/s) in the last {spec.hold_last:g} s.", "",
              *_holds(s), "", "## Robustness of the linear loop", "",
              "The loop broken at the voltage (linear_loop.margins), the params file's gains "
              "with each law; the gain-variable one at standstill (K_v = 1 + K_1) and at speed "
              "(K_v = 1).", "", *_margins(lin),
              "", "## Limits", "", "| quantity | value | how |", "|---|---|---|"]
    rate, stall, acc = s["rate_limit"], s["stall_force"], s["accuracy"]
    lines += [
        f"| no-load rate limit | {rate['rate_limit_mps'] * 1e3:.1f} mm/s | peak velocity of a "
        f"{_mm(spec.rate_step)} step out (extend {rate['extend_mps'] * 1e3:.1f}) and back "
        f"(retract {rate['retract_mps'] * 1e3:.1f}) |",
        f"| stall force | {stall['stall_force_n'] / 1e3:.2f} kN | the largest opposing force "
        f"held (ramped up in {spec.stall_ramp_time:g} s, held {spec.stall_hold_time:g} s, the "
        f"piston yielding less than {_mm(spec.stall_yield)}); the current limit and the relief "
        f"valves allow {stall['expected_n'] / 1e3:.2f} kN |",
        f"| threshold, fixed PID | {s['threshold_fixed_m'] * 1e6:.3g} um | smallest step the "
        f"piston follows half-way within {spec.threshold_window:g} s, and every larger one |",
        f"| threshold, gain-variable PID | {s['threshold_gain_variable_m'] * 1e6:.3g} um | same, "
        f"K_v of eq. (11) on the same base gains |",
        f"| positioning error under {acc['load_n'] / 1e3:g} kN | {acc['mean_error_m'] * 1e6:.3g} um "
        f"(largest {acc['max_error_m'] * 1e6:.3g} um) | setpoint held, the load from 0.1 s, the "
        f"last second of {spec.accuracy_time:g} s |", ""]
    return "\n".join(lines)


def run_datasheet(out: Path | str, params_file=None, mode: str | None = None,
                  spec_file=None, overrides: dict | None = None, workers: int | None = None,
                  echo=print) -> dict:
    """Measure and write the datasheet into `out`; returns what datasheet.json holds."""
    spec = Spec.load(spec_file, **(overrides or {}))
    act = Actuator.of(params_file, mode)
    spec.check(act)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = measure(act, spec, workers, echo)
    wall = time.perf_counter() - t0
    curves = linear_curves(act, spec)
    sines = _with_linear(act, rows)
    result = {"params_file": str(params_file or "config/eha.yaml"), "wall_s": wall,
              "controller": asdict(act.controller), "spec": asdict(spec),
              "summary": summary(rows, spec.phase_step), "linear": linear_summary(act, curves, sines)}
    with (out / "response.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(sines)
    write_json(out / "datasheet.json", result)
    bode_figure(out / "bode.png", sines, curves, act.params.stroke)
    stiffness_figure(out / "stiffness.png", sines, curves)
    (out / "datasheet.md").write_text(markdown(act, spec, result))
    return result
