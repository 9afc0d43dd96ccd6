"""Benchmark of the headless core on the step-and-load scenario (Fig. 14).

Prints, as name=value: the real-time factor of the closed loop (simulated s per wall s, best
of CORE_REPEATS after warm-up), its maximum position error against the tight-tolerance Radau
reference, the speed-up numba gives over the same code run as plain Python, and the wall time
of the default datasheet (`eha datasheet`) on every core and on one, and the runs per second of
a study (`eha study`) on a local Dask cluster of one worker and of one per core, and the wall
time of `eha fit` on a known answer.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.scenarios import build, load_scenarios
from eha_sim.solvers.radau import ReferencePlant

PYTHON_SPAN_S = 0.3  # simulated span timed without numba (plain Python is slow)
# Runs of the core loop timed, the best counted: one is ~50 ms, and this shared 2-vCPU machine
# slows a whole run by up to 1.5x now and then.
CORE_REPEATS = 10


def _timed(scenario, plant_cls=None, duration=None):
    run = scenario.runs[0]
    plant, controller = build(scenario, run)
    if plant_cls is not None:
        plant = plant_cls(plant.params)
    duration = duration or scenario.duration
    t0 = time.perf_counter()
    tr = run_closed_loop(plant, controller, scenario.setpoint, scenario.load, duration,
                         scenario.control_period)
    return tr, time.perf_counter() - t0, plant


def python_rtf() -> float:
    """Real-time factor of the first PYTHON_SPAN_S of the scenario with numba disabled."""
    code = ("from eha_sim.tools.bench import _timed; from eha_sim.experiments import load_scenarios;"
            f"s=load_scenarios()['step_load']; _,w,_=_timed(s, duration={PYTHON_SPAN_S});"
            f"print({PYTHON_SPAN_S}/w)")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def run_bench(reference: bool = True) -> dict[str, float]:
    s = load_scenarios()["step_load"]
    _timed(s, duration=0.01)  # load the compiled model
    walls, tr, plant = [], None, None
    for _ in range(CORE_REPEATS):
        tr, wall, plant = _timed(s)
        walls.append(wall)
    ticks = round(s.duration / s.control_period)
    out = {
        "core_rtf": round(s.duration / min(walls), 1),
        "core_rtf_median": round(s.duration / float(np.median(walls)), 1),
        "core_us_per_tick": round(min(walls) / ticks * 1e6, 1),
        "core_steps_per_tick": round(plant.step_stats["steps"] / ticks, 2),
    }
    _, short_wall, _ = _timed(s, duration=PYTHON_SPAN_S)
    py = python_rtf()
    out["core_rtf_first_span"] = round(PYTHON_SPAN_S / short_wall, 1)
    out["python_rtf_first_span"] = round(py, 2)
    out["numba_speedup"] = round(PYTHON_SPAN_S / short_wall / py, 1)
    out.update(datasheet_walls())
    out.update(study_throughput())
    out.update(fit_wall())
    if reference:
        ref, ref_wall, _ = _timed(s, ReferencePlant)
        out["core_max_err_m"] = float(f"{np.abs(tr['position'] - ref['position']).max():.3g}")
        out["reference_rtf"] = round(s.duration / ref_wall, 2)
    return out


def datasheet_walls() -> dict[str, float]:
    """Wall time of the whole default datasheet (measurements, figures, files), with one
    worker process per core and with a single worker, and the ratio."""
    from eha_sim.tools.datasheet import run_datasheet

    out = {}
    for name, workers in (("datasheet_wall_s", os.cpu_count() or 1), ("datasheet_one_worker_wall_s", 1)):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_datasheet(tmp, workers=workers, echo=lambda *a, **k: None)
            out[name] = round(time.perf_counter() - t0, 1)
    out["datasheet_workers"] = os.cpu_count() or 1
    out["datasheet_parallel_speedup"] = round(out["datasheet_one_worker_wall_s"] / out["datasheet_wall_s"], 2)
    return out


STUDY_RUNS = 60


def study_throughput(rounds: int = 2) -> dict[str, float]:
    """Runs per second of the example tolerance study (its first STUDY_RUNS runs) on a local
    Dask cluster of 1 worker and of one per core, the cluster started and every worker's
    compiled model loaded before the clock starts; the best of `rounds` interleaved rounds,
    and the ratio."""
    from distributed import wait

    from eha_sim.experiments.study import Study, run_one
    from eha_sim.model.params import config_dir
    from eha_sim.tools.study import dask_client

    study = Study.load(config_dir() / "studies" / "tolerance.yaml")
    inputs = study.inputs()[:STUDY_RUNS]
    cores = os.cpu_count() or 1
    names = {1: "study_runs_per_s_1_worker", cores: f"study_runs_per_s_{cores}_workers"}
    out = dict.fromkeys(names.values(), 0.0)
    for _ in range(rounds):
        for workers, name in names.items():
            with dask_client(None, workers) as client:
                client.run(run_one, study, 0, inputs[0])  # every worker: its compiled model loaded
                t0 = time.perf_counter()
                futures = [client.submit(run_one, study, i, x, pure=False) for i, x in enumerate(inputs)]
                wait(futures)
                out[name] = max(out[name], round(len(inputs) / (time.perf_counter() - t0), 2))
                del futures
    out["study_parallel_ratio"] = round(out[names[cores]] / out[names[1]], 2)
    return out


# The ground truth of `fit_wall` (and of tests/unit/test_fit.py): the default plant with these
# parameters changed, measured with this noise.
FIT_CHANGES = {"viscous_friction": 1.3, "coulomb_friction": 0.8, "pump_internal_leakage": 2.0,
               "bulk_modulus": 0.85}
FIT_NOISE = {"position": 2e-6, "velocity": 5e-4, "p1": 5e3, "p2": 5e3, "motor_speed": 0.5}


FIT_SEEDS = range(1, 11)  # noise seeds of the fit's calibration


def fit_wall() -> dict[str, float | str]:
    """The fit of the four changed parameters from 3 s of the excitation with a load step,
    measured with noise, over FIT_SEEDS: its wall time (the worst and the mean), the largest
    error of an estimate, and how many of the 95 % intervals hold the truth (of all, and per
    parameter: a calibrated interval holds it about 19 times in 20)."""
    from eha_sim.experiments.fit import excitation, fit, synthetic_record
    from eha_sim.experiments.profiles import Profile
    from eha_sim.model.params import load_params

    start = load_params()
    truth = start.with_(**{k: getattr(start, k) * f for k, f in FIT_CHANGES.items()})
    walls, errors, held = [], [], {k: 0 for k in FIT_CHANGES}
    for seed in FIT_SEEDS:
        record = synthetic_record(truth, excitation, Profile(kind="step", start=1.5, value=1e4),
                                  3.0, FIT_NOISE, seed)
        t0 = time.perf_counter()
        result = fit(record, start, list(FIT_CHANGES), sigma=FIT_NOISE)
        walls.append(time.perf_counter() - t0)
        errors += [abs(e.value / getattr(truth, e.key) - 1) for e in result.estimates]
        for e in result.estimates:
            held[e.key] += e.low <= getattr(truth, e.key) <= e.high
    n = len(FIT_SEEDS)
    return {"fit_wall_s": round(max(walls), 1), "fit_wall_mean_s": round(float(np.mean(walls)), 1),
            "fit_max_error_pct": round(100 * max(errors), 2),
            "fit_coverage": f"{sum(held.values())}/{n * len(held)}",
            **{f"fit_coverage_{k}": f"{h}/{n}" for k, h in held.items()}}
