"""Studies on the headless core: a scenario's run under parameter grids and Monte Carlo samples.

A study file (config/studies/*.yaml) names a base scenario and one of its runs, the plant and
controller keys to vary (a grid of values; normal around the base value with a standard
deviation; uniform within +/- a percentage of it), the number of samples and a seed, the
metrics to collect and optional spec limits. `Study.inputs()` gives every run's overrides in a
fixed order (the seed decides them); `run_one` runs one and returns its row; `study_yield` and
`sensitivity` read the rows. Pure: the tool runs the rows on Dask and stores them.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import stats

from eha_controller import PidConfig
from eha_sim.errors import StudyError
from eha_sim.experiments.metrics import run_metrics
from eha_sim.experiments.scenarios import Run, Scenario, build, load_scenarios
from eha_sim.model.params import EhaParams, config_dir, read_yaml
from eha_sim.model.rules import check_keys

STUDY_KEYS = ("scenario", "run", "samples", "seed", "vary", "metrics", "specs")
KINDS = ("grid", "normal", "uniform")
# the numeric keys a study may vary, and whose section they are in
PLANT_KEYS = tuple(f.name for f in fields(EhaParams) if f.type in ("float", float))
CONTROLLER_KEYS = tuple(f.name for f in fields(PidConfig) if f.type in ("float", float))



@dataclass(frozen=True)
class Variation:
    """How one key varies: `grid` (values), `normal` (std, same unit as the key, around the
    base value) or `uniform` (pct: within +/- pct % of the base value)."""

    kind: str
    values: tuple = ()
    std: float = 0.0
    pct: float = 0.0

    @classmethod
    def parse(cls, key: str, spec: Any) -> Variation:
        where = f"vary.{key}"
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in KINDS:
            raise StudyError(f"{where}: must be one of {{grid: [values]}}, {{normal: {{std: S}}}}, "
                             f"{{uniform: {{pct: P}}}}")
        kind, body = next(iter(spec.items()))
        if kind == "grid":
            if not (isinstance(body, list) and body and all(_finite(v) for v in body)):
                raise StudyError(f"{where}.grid: must be a non-empty list of numbers")
            return cls(kind, values=tuple(float(v) for v in body))
        field = "std" if kind == "normal" else "pct"
        if not (isinstance(body, dict) and set(body) == {field} and _finite(body[field])
                and body[field] >= 0):
            raise StudyError(f"{where}.{kind}: must be {{{field}: a number >= 0}}")
        if kind == "uniform" and body[field] >= 100:
            raise StudyError(f"{where}.uniform: pct={body[field]!r} must be below 100 (a draw "
                             "keeps the sign of the base value)")
        return cls(kind, **{field: float(body[field])})

    def check(self, key: str, base: float) -> None:
        """StudyError where the draws around `base` leave its sign: a normal std above a
        third of a positive base (a 3-sigma draw at or below 0)."""
        if self.kind == "normal" and base > 0 and self.std > base / 3:
            raise StudyError(f"vary.{key}.normal: std={self.std!r} must be at most a third of "
                             f"the base value {base:g} (3-sigma draws stay positive)")


def read_mapping(path: Path, keys, what: str) -> dict[str, Any]:
    """A study or tune file: YAML (numbers as rclpy reads them), a mapping of known keys."""
    try:
        doc = read_yaml(path.read_text())
    except yaml.YAMLError as exc:
        raise StudyError(f"{path}: not YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise StudyError(f"{path}: must be a mapping of {list(keys)}")
    check_keys(doc, keys, what, StudyError, required=False)
    return doc


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Study:
    name: str
    scenario: Scenario
    run: Run
    samples: int
    seed: int
    vary: dict[str, Variation]
    metrics: tuple[str, ...]
    specs: dict[str, tuple[float, float]]  # metric -> (min, max), +/- inf where open
    base: dict[str, float]  # the varied keys' values in the base run
    nominal: dict[str, float]  # the metrics of the base run
    params_file: str | None = None

    @classmethod
    def load(cls, path: Path | str, params_file=None, scenarios_file=None) -> Study:
        """A study file, checked: StudyError naming the key and the rule."""
        path = Path(path)
        doc = read_mapping(path, STUDY_KEYS, "study")
        for key in ("scenario", "samples", "metrics"):
            if key not in doc:
                raise StudyError(f"{path}: missing study key {key!r}")
        for key in ("scenario", "run"):
            if key in doc and not isinstance(doc[key], str):
                raise StudyError(f"{key}={doc[key]!r}: must be a name")
        scenarios = load_scenarios(scenarios_file)
        if doc["scenario"] not in scenarios:
            raise StudyError(f"scenario={doc['scenario']!r}: must be one of {sorted(scenarios)}")
        scenario = scenarios[doc["scenario"]]
        runs = {r.name: r for r in scenario.runs}
        run_name = doc.get("run", scenario.runs[0].name)
        if run_name not in runs:
            raise StudyError(f"run={run_name!r}: must be a run of {scenario.name}: {sorted(runs)}")
        samples = doc["samples"]
        if type(samples) is not int or samples < 1:
            raise StudyError(f"samples={samples!r}: must be a whole number >= 1")
        seed = doc.get("seed", 0)
        if type(seed) is not int or seed < 0:
            raise StudyError(f"seed={seed!r}: must be a whole number >= 0")
        vary = doc.get("vary") or {}
        if not isinstance(vary, dict) or not vary:
            raise StudyError("vary: must map at least one key to how it varies")
        check_keys(vary, PLANT_KEYS + CONTROLLER_KEYS, "vary (numeric plant or controller)",
                   StudyError, required=False)
        variations = {k: Variation.parse(k, v) for k, v in vary.items()}
        run = runs[run_name]
        base = base_values(scenario, run, params_file)
        for k, v in variations.items():
            v.check(k, base[k])
        nominal = run_metrics(scenario, run, params_file)  # nothing varied: names and values
        metrics = doc["metrics"]
        if not (isinstance(metrics, list) and metrics and all(
                isinstance(m, str) and m in nominal for m in metrics)):
            raise StudyError(f"metrics={metrics!r}: must be a list of {scenario.kind} metrics: "
                             f"{sorted(nominal)}")
        specs = {}
        if not isinstance(doc.get("specs") or {}, dict):
            raise StudyError("specs: must map metrics to {min: N}, {max: N} or both")
        for m, limit in (doc.get("specs") or {}).items():
            if m not in metrics:
                raise StudyError(f"specs.{m}: must be one of the study's metrics {metrics}")
            if not (isinstance(limit, dict) and limit and set(limit) <= {"min", "max"}
                    and all(_finite(v) for v in limit.values())):
                raise StudyError(f"specs.{m}: must be {{min: N}}, {{max: N}} or both")
            specs[m] = (float(limit.get("min", -math.inf)), float(limit.get("max", math.inf)))
            if specs[m][0] > specs[m][1]:
                raise StudyError(f"specs.{m}: min={specs[m][0]:g} must not exceed max={specs[m][1]:g}")
        return cls(path.stem, scenario, run, samples, seed, variations, tuple(metrics), specs,
                   {k: base[k] for k in variations}, {m: nominal[m] for m in metrics},
                   None if params_file is None else str(params_file))

    def inputs(self) -> list[dict[str, float]]:
        """The overrides of every run: the grids' product, each with `samples` random draws
        of the others (numpy's PCG64 from `seed`, drawn in the order of the file)."""
        grids = {k: v.values for k, v in self.vary.items() if v.kind == "grid"}
        rng = np.random.default_rng(self.seed)
        out = []
        for point in itertools.product(*grids.values()):
            for _ in range(self.samples):
                row = dict(zip(grids, point, strict=True))
                for k, v in self.vary.items():
                    b = self.base[k]
                    if v.kind == "normal":
                        row[k] = float(rng.normal(b, v.std))
                    elif v.kind == "uniform":
                        row[k] = float(rng.uniform(b * (1 - v.pct / 100), b * (1 + v.pct / 100)))
                out.append({k: row[k] for k in self.vary})
        return out


def base_values(scenario: Scenario, run: Run, params_file=None) -> dict[str, float]:
    """Every numeric plant and controller value of a scenario's run."""
    plant, controller = build(scenario, run, params_file)
    return {**{k: getattr(plant.params, k) for k in PLANT_KEYS},
            **{k: getattr(controller.config, k) for k in CONTROLLER_KEYS}}


def run_id(study: Study, index: int, overrides: dict[str, float]) -> str:
    """A run's key: what decides its row (the scenario and run as defined, the params file's
    text, the metrics, its index and inputs), so a rerun of the same study skips it and a
    changed study or params file runs anew (config/eha.yaml when the study names none)."""
    params = Path(study.params_file or config_dir() / "eha.yaml").read_text()
    blob = json.dumps([repr(study.scenario), repr(study.run), params, study.metrics, index,
                       sorted(overrides.items())])
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_one(study: Study, index: int, overrides: dict[str, float]) -> dict[str, Any]:
    """One run's row: its key, index, inputs, metrics and status ("ok", or the error: a run
    whose parameters are refused or whose integration fails is a row too)."""
    row: dict[str, Any] = {"run_id": run_id(study, index, overrides), "index": index, **overrides}
    row.update({m: math.nan for m in study.metrics})
    t0 = time.perf_counter()
    plant_over = {k: v for k, v in overrides.items() if k in PLANT_KEYS}
    ctrl_over = {k: v for k, v in overrides.items() if k in CONTROLLER_KEYS}
    run = replace(study.run, plant={**study.run.plant, **plant_over},
                  controller={**study.run.controller, **ctrl_over})
    try:
        metrics = run_metrics(study.scenario, run, study.params_file)
        row.update({m: metrics[m] for m in study.metrics})
        row["status"] = "ok"
    except (ValueError, RuntimeError) as exc:  # refused parameters, a failed integration
        row["status"] = f"error: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    return row


def passes(row: dict[str, Any], specs: dict[str, tuple[float, float]]) -> bool:
    return row["status"] == "ok" and all(lo <= row[m] <= hi for m, (lo, hi) in specs.items())


def study_yield(rows: list[dict[str, Any]], specs: dict[str, tuple[float, float]]) -> float:
    """The fraction of runs within every spec limit (a failed run is outside)."""
    return sum(passes(r, specs) for r in rows) / len(rows) if rows else math.nan


def sensitivity(rows: list[dict[str, Any]], keys, metrics) -> dict[str, list[tuple[str, float]]]:
    """Per metric, the varied keys ranked by |Spearman rank correlation| with it (over the
    runs that finished; a key held constant, or a constant metric, ranks with 0)."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = {}
    for m in metrics:
        y = np.array([r[m] for r in ok], dtype=float)
        ranking = []
        for k in keys:
            x = np.array([r[k] for r in ok], dtype=float)
            finite = np.isfinite(x) & np.isfinite(y)
            rho = 0.0
            if finite.sum() > 2 and np.ptp(x[finite]) > 0 and np.ptp(y[finite]) > 0:
                rho = float(stats.spearmanr(x[finite], y[finite]).statistic)
            ranking.append((k, rho))
        out[m] = sorted(ranking, key=lambda kr: -abs(kr[1]))
    return out
