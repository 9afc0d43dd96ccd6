"""`eha study`: every run of a study on Dask distributed, the rows stored as they finish.

By default a LocalCluster on this machine (one single-threaded worker process per core, on
127.0.0.1, nothing to start); with `scheduler` an existing cluster (`tcp://host:8786`) whose
workers have this package installed. The rows go into `OUT/runs/part-NNNNN.parquet` as they
finish (each part written whole, then renamed into place), so an interrupted study loses at
most the rows of the last second (Ctrl-C or SIGTERM: the finished runs are written, the
command exits 130 saying so), and a rerun skips the runs already stored (keyed by their
inputs); once every run is done the parts become one `OUT/runs/all.parquet`. After the runs:
`summary.md`, `summary.json` and a histogram per metric.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from pathlib import Path

import matplotlib
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eha_sim.experiments.study import (  # noqa: E402
    Study,
    passes,
    run_id,
    run_one,
    sensitivity,
    study_yield,
)
from eha_sim.tools.jsonfile import write_json  # noqa: E402
from eha_sim.tools.signals import interruptible  # noqa: E402

FLUSH_S = 1.0  # rows are written at least this often while runs finish
POLL_S = 0.05  # s between looks at the finished runs (and at a Ctrl-C)
RUNS = "runs"


def stored_rows(out: Path) -> list[dict]:
    """The rows written so far (none: []), each run once."""
    rows, seen = [], set()
    for part in sorted((out / RUNS).glob("*.parquet")):
        for row in pq.read_table(part).to_pylist():
            if row["run_id"] not in seen:
                seen.add(row["run_id"])
                rows.append(row)
    return rows


def _write(path: Path, rows: list[dict]) -> None:
    """A Parquet file written whole, then renamed into place."""
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(pa.Table.from_pylist(rows), tmp)
    os.replace(tmp, path)


def _write_part(out: Path, rows: list[dict]) -> None:
    folder = out / RUNS
    folder.mkdir(parents=True, exist_ok=True)
    numbers = [int(p.stem.split("-")[1]) for p in folder.glob("part-*.parquet")]
    _write(folder / f"part-{max(numbers, default=-1) + 1:05d}.parquet", rows)


def compact(out: Path) -> list[dict]:
    """Every row into one file, runs/all.parquet, and the parts removed (a crash between the
    two leaves rows twice on disk, which stored_rows reads once); returns the rows."""
    rows = stored_rows(out)
    parts = list((out / RUNS).glob("part-*.parquet"))
    if parts:
        _write(out / RUNS / "all.parquet", rows)
        for part in parts:
            part.unlink()
    return rows


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client on `scheduler`, or on a LocalCluster of `workers` single-threaded worker
    processes (default: one per core) on 127.0.0.1, closed with the client."""
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    # no dashboard; the scheduler's HTTP server (health and metrics routes, always started)
    # on a free port of 127.0.0.1, not on 8787, which another cluster or a study may hold
    with LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                      processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      scheduler_kwargs={"dashboard": False}) as cluster, \
            Client(cluster) as client:
        yield client


def run_rows(study: Study, out: Path, scheduler: str | None = None, workers: int | None = None,
             echo=print) -> tuple[int, int]:
    """Run the study's runs not stored yet; (runs done before, runs done now)."""
    from distributed import as_completed
    from tqdm import tqdm

    inputs = study.inputs()
    for tmp in (out / RUNS).glob(".*.tmp"):  # a part cut off by a crash: its runs run again
        tmp.unlink()
    done = {r["run_id"] for r in stored_rows(out)}
    todo = [(i, x) for i, x in enumerate(inputs) if run_id(study, i, x) not in done]
    before = len(inputs) - len(todo)
    echo(f"study {study.name}: {len(inputs)} runs of {study.scenario.name}/{study.run.name}, "
         f"{before} stored, {len(todo)} to run", flush=True)
    if not todo:
        return before, 0
    with dask_client(scheduler, workers) as client, interruptible() as stop:
        futures = [client.submit(run_one, study, i, x, pure=False) for i, x in todo]
        done = as_completed(futures)
        buffer, flushed, ran = [], time.monotonic(), 0
        try:
            with tqdm(total=len(inputs), initial=before, unit="run", desc=study.name) as bar:
                while not done.is_empty() and not stop.is_set():
                    for fut in done.next_batch(block=False):
                        buffer.append(fut.result())
                        fut.release()
                        ran += 1
                        bar.update()
                    if buffer and time.monotonic() - flushed >= FLUSH_S:
                        _write_part(out, buffer)
                        buffer, flushed = [], time.monotonic()
                    stop.wait(POLL_S)
        finally:  # also on a lost cluster: what finished is kept
            if buffer:
                _write_part(out, buffer)
        del futures, done
    if stop.is_set():
        raise StudyInterrupted(f"study {study.name}: interrupted, {before + ran} of "
                               f"{len(inputs)} runs stored in {out / RUNS}; the same command "
                               "runs the rest")
    return before, len(todo)


class StudyInterrupted(Exception):
    """Ctrl-C or SIGTERM: the runs that finished are stored, the rest is for a rerun."""


BINS = 30


def bins(values: list[float]) -> np.ndarray:
    """Bin edges: BINS equal bins over the range, or where the values take at most BINS
    distinct levels (a metric counted in ticks, or constant), one bin centred on each level."""
    levels = np.unique(values)
    if len(levels) > BINS:
        return np.linspace(levels[0], levels[-1], BINS + 1)
    gaps = np.diff(levels)
    half = 0.5 * (gaps.min() if len(gaps) else max(abs(levels[0]) * 1e-3, 1e-12))
    mids = 0.5 * (levels[1:] + levels[:-1])
    return np.concatenate([[levels[0] - half], mids, [levels[-1] + half]])


def histogram(path: Path, study: Study, metric: str, rows: list[dict]) -> None:
    """The metric's distribution over the runs, the nominal and the spec limits drawn behind
    the bars (a bar at the nominal value stays visible)."""
    values = [r[metric] for r in rows if r["status"] == "ok" and math.isfinite(r[metric])]
    fig, ax = plt.subplots(figsize=(6, 4))
    if values:
        ax.hist(values, bins=bins(values), color="C0", edgecolor="k", lw=0.5, zorder=2,
                label=f"{len(values)} runs")
    ax.axvline(study.nominal[metric], color="k", ls="--", lw=1, zorder=1, label="nominal")
    for limit in study.specs.get(metric, ()):
        if math.isfinite(limit):
            ax.axvline(limit, color="C3", lw=2, zorder=1, label=f"spec limit {limit:g}")
    ax.set(xlabel=metric, ylabel="runs", title=f"{study.name}: {metric}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summarize(study: Study, out: Path, rows: list[dict]) -> dict:
    """summary.json, summary.md and the histograms of the stored rows."""
    ok = [r for r in rows if r["status"] == "ok"]
    ranking = sensitivity(rows, list(study.vary), study.metrics)
    stats = {}
    for m in study.metrics:
        v = [r[m] for r in ok if math.isfinite(r[m])]
        stats[m] = {"nominal": study.nominal[m], "mean": sum(v) / len(v) if v else math.nan,
                    "min": min(v, default=math.nan), "max": max(v, default=math.nan),
                    "within_spec": (sum(passes(r, {m: study.specs[m]}) for r in rows) / len(rows)
                                    if m in study.specs else None)}
        histogram(out / f"hist_{m}.png", study, m, rows)
    result = {"study": study.name, "runs": len(rows), "failed": len(rows) - len(ok),
              "yield": study_yield(rows, study.specs), "specs": study.specs, "metrics": stats,
              "sensitivity": {m: [[k, rho] for k, rho in r] for m, r in ranking.items()}}
    write_json(out / "summary.json", result)
    (out / "summary.md").write_text(_markdown(study, result))
    return result


def _limit(metric: str, lo: float, hi: float) -> str:
    if math.isinf(lo):
        return f"{metric} <= {hi:g}"
    return f"{metric} >= {lo:g}" if math.isinf(hi) else f"{lo:g} <= {metric} <= {hi:g}"


def _markdown(study: Study, result: dict) -> str:
    specs = ", ".join(_limit(m, lo, hi) for m, (lo, hi) in study.specs.items()) or "none"
    lines = [f"# Study {study.name}", "",
             f"{result['runs']} runs of {study.scenario.name}/{study.run.name} "
             f"({result['failed']} failed); seed {study.seed}. Varied: "
             + ", ".join(f"{k} ({v.kind})" for k, v in study.vary.items()) + ".", "",
             f"Yield (every spec met): {result['yield']:.1%}. Specs: {specs}.", "",
             "| metric | nominal | mean | min | max | within its spec | most sensitive to (Spearman rho) |",
             "|---|---|---|---|---|---|---|"]
    for m, s in result["metrics"].items():
        top = ", ".join(f"{k} {rho:+.2f}" for k, rho in result["sensitivity"][m][:3])
        within = "-" if s["within_spec"] is None else f"{s['within_spec']:.1%}"
        lines.append(f"| {m} | {s['nominal']:.4g} | {s['mean']:.4g} | {s['min']:.4g} | "
                     f"{s['max']:.4g} | {within} | {top} |")
    lines += [""] + [f"![{m}](hist_{m}.png)" for m in result["metrics"]] + [""]
    return "\n".join(lines)


def run_study(study_file, out, scheduler=None, workers=None, params_file=None,
              scenarios_file=None, echo=print) -> dict:
    echo(f"study {study_file}: checking it, then the nominal run (nothing varied)", flush=True)
    study = Study.load(study_file, params_file, scenarios_file)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    before, now = run_rows(study, out, scheduler, workers, echo)
    wanted = {run_id(study, i, x) for i, x in enumerate(study.inputs())}
    rows = sorted((r for r in compact(out) if r["run_id"] in wanted), key=lambda r: r["index"])
    result = summarize(study, out, rows)
    result.update(stored_before=before, ran=now)
    return result
