"""Gain tuning on the headless core: controller keys within bounds minimising a weighted
objective over one or several scenarios, optionally over a Monte Carlo set of plants.

The objective of gains g is sum over scenarios and metrics of w * m(g) / m(g0), averaged over
the plants, g0 the params file's gains: 1 per weight at the start, whatever the metrics' units.
A run that fails or never settles costs PENALTY. Gains that break a robustness bound of the
tune file (`margins`: the linear loop's sensitivity peak, gain and phase margins with each law,
the gain-variable one at standstill; `hold`: a hold scenario under each of its loads, every run
at rest) cost PENALTY per weight and per broken bound, whatever their metrics. The optimiser is
scipy's
differential_evolution (global, bounded, derivative-free: the metrics of a nonlinear loop are
not smooth in the gains), its population started at g0 and evaluated by a map the caller
gives (Dask's in the tool).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution

from eha_sim.experiments import linear_loop
from eha_sim.experiments.metrics import run_metrics
from eha_sim.experiments.scenarios import Scenario, controller_config, load_scenarios
from eha_sim.experiments.study import (
    CONTROLLER_KEYS,
    PLANT_KEYS,
    Study,
    StudyError,
    base_values,
    read_mapping,
)
from eha_sim.model.params import load_params
from eha_sim.model.rules import check_keys

TUNE_KEYS = ("objective", "gains", "robust", "hold", "margins", "maxiter", "popsize", "seed")
# margins: key -> (what it bounds in linear_loop.margins, the bound's side: +1 at most, -1 at least)
MARGINS = {"sensitivity_peak": ("sensitivity_peak", 1), "gain_margin_db": ("gain_margin_db", -1),
           "phase_margin_deg": ("phase_margin_deg", -1)}
PENALTY = 1e3  # per weight: a failed or unsettled run


@dataclass(frozen=True)
class Tuning:
    objective: dict[str, dict[str, float]]  # scenario -> metric -> weight
    scenarios: dict[str, Scenario]
    gains: dict[str, tuple[float, float]]  # controller key -> (low, high)
    plants: tuple[dict[str, float], ...]  # plant overrides of each plant the objective averages
    maxiter: int
    popsize: int
    seed: int
    params_file: str | None = None
    holds: tuple[Scenario, ...] = ()  # a hold scenario under each load of `hold`
    hold_peak_to_peak: float = math.inf  # m, at most, from its settle_time on (no slip at the end)
    margins: tuple[tuple[str, float], ...] = ()  # (MARGINS key, bound)

    @classmethod
    def load(cls, path: Path | str, params_file=None, scenarios_file=None) -> Tuning:
        """A tune file, checked: StudyError naming the key and the rule."""
        path = Path(path)
        doc = read_mapping(path, TUNE_KEYS, "tune")
        for key in ("objective", "gains"):
            if not isinstance(doc.get(key), dict) or not doc[key]:
                raise StudyError(f"{key}: must be a non-empty mapping")
        known = load_scenarios(scenarios_file)
        for name, weights in doc["objective"].items():
            if name not in known:
                raise StudyError(f"objective.{name}: must be a scenario of {sorted(known)}")
            if not (isinstance(weights, dict) and weights and all(
                    isinstance(w, (int, float)) and w > 0 for w in weights.values())):
                raise StudyError(f"objective.{name}: must map metrics to weights > 0")
        check_keys(doc["gains"], CONTROLLER_KEYS, "gains (numeric controller)", StudyError,
                   required=False)
        gains = {}
        for k, b in doc["gains"].items():
            if not (isinstance(b, list) and len(b) == 2 and all(isinstance(v, (int, float)) for v in b)
                    and 0 <= b[0] < b[1]):
                raise StudyError(f"gains.{k}: must be [low, high] with 0 <= low < high")
            gains[k] = (float(b[0]), float(b[1]))
        plants: tuple[dict[str, float], ...] = ({},)
        robust = doc.get("robust")
        if robust is not None:
            if not (isinstance(robust, dict) and set(robust) == {"study", "samples"}
                    and isinstance(robust["study"], str)
                    and type(robust["samples"]) is int and robust["samples"] >= 1):
                raise StudyError("robust: must be {study: FILE, samples: N >= 1}")
            study = Study.load(path.parent / robust["study"], params_file, scenarios_file)
            plants = tuple({k: v for k, v in x.items() if k in PLANT_KEYS}
                           for x in study.inputs()[: robust["samples"]])
        holds, peak_to_peak = _holds(doc.get("hold"), known)
        margins = _margins(doc.get("margins"))
        ints = {k: doc.get(k, d) for k, d in (("maxiter", 10), ("popsize", 6), ("seed", 0))}
        for k, v in ints.items():
            if type(v) is not int or v < (0 if k == "seed" else 1):
                raise StudyError(f"{k}={v!r}: must be a whole number >= {0 if k == 'seed' else 1}")
        t = cls({n: dict(w) for n, w in doc["objective"].items()},
                {n: known[n] for n in doc["objective"]}, gains, plants, **ints,
                params_file=None if params_file is None else str(params_file), holds=holds,
                hold_peak_to_peak=peak_to_peak, margins=margins)
        t.check_metrics()
        return t

    def check_metrics(self) -> None:
        names = {n: set(metrics_of(self, n, {}, {})) for n in self.objective}
        for n, weights in self.objective.items():
            unknown = sorted(set(weights) - names[n])
            if unknown:
                raise StudyError(f"objective.{n}: unknown metric(s) {unknown}; "
                                 f"{n} measures {sorted(names[n])}")


def _holds(spec: Any, known: dict[str, Scenario]) -> tuple[tuple[Scenario, ...], float]:
    """`hold: {scenario: NAME, loads: [N, ...], peak_to_peak: M}`: the hold scenario under
    each load (its load profile's value replaced), and the bound."""
    if spec is None:
        return (), math.inf
    rule = "hold: must be {scenario: a hold scenario, loads: [forces in N], peak_to_peak: m > 0}"
    if not (isinstance(spec, dict) and set(spec) == {"scenario", "loads", "peak_to_peak"}
            and spec["scenario"] in known and known[spec["scenario"]].kind == "hold"
            and isinstance(spec["loads"], list) and spec["loads"]
            and all(isinstance(f, (int, float)) and not isinstance(f, bool) for f in spec["loads"])
            and isinstance(spec["peak_to_peak"], (int, float)) and spec["peak_to_peak"] > 0):
        raise StudyError(rule)
    s = known[spec["scenario"]]
    return (tuple(replace(s, load=replace(s.load, value=float(f))) for f in spec["loads"]),
            float(spec["peak_to_peak"]))


def _margins(spec: Any) -> tuple[tuple[str, float], ...]:
    """`margins: {sensitivity_peak: at most, gain_margin_db: at least, phase_margin_deg: at
    least}` (any of them)."""
    if spec is None:
        return ()
    if not (isinstance(spec, dict) and spec and set(spec) <= set(MARGINS) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec.values())):
        raise StudyError(f"margins: must map some of {list(MARGINS)} to numbers")
    return tuple((k, float(v)) for k, v in spec.items())


def robustness(t: Tuning, gains: dict[str, float]) -> dict[str, Any]:
    """What the tune file bounds, for some gains, on every plant the objective runs (the
    nominal, or the `robust:` set): the linear loop's margins with each law (the params
    file's and the first objective scenario's settings, these gains; per law the worst over
    the plants), the holds, and the bounds they break, naming the plant where there are
    several (the holds are not run when a margin is broken already)."""
    name = next(iter(t.objective))
    s, run = t.scenarios[name], t.scenarios[name].runs[0]
    cfg = controller_config({**s.controller, **run.controller, **gains}, t.params_file)
    out: dict[str, Any] = {"margins": {}, "holds": [], "broken": []}
    n = len(t.plants)
    ons = [f" on plant {i + 1} of {n}" if n > 1 else "" for i in range(n)]  # in what breaks
    for plant, on in zip(t.plants, ons, strict=True):
        params = load_params(t.params_file, **{k: v for k, v in {
            **s.plant, **run.plant, **plant}.items() if k in PLANT_KEYS})
        for law, m in linear_loop.law_margins(params, cfg, s.control_period).items():
            worst = out["margins"].setdefault(law, dict(m))
            worst["stable"] = worst["stable"] and m["stable"]
            for field, side in MARGINS.values():
                worst[field] = side * max(side * worst[field], side * m[field])
            if not m["stable"]:
                out["broken"].append(f"{law}: the linear loop is unstable{on}")
            for key, bound in t.margins:
                value, side = m[MARGINS[key][0]], MARGINS[key][1]
                if side * (value - bound) > 0 or not math.isfinite(value) and side > 0:
                    out["broken"].append(f"{law}: {key} {value:.3g} ({'at most' if side > 0 else 'at least'} "
                                         f"{bound:g}){on}")
    if out["broken"]:
        return out
    for i, (plant, on) in enumerate(zip(t.plants, ons, strict=True)):
        for h in t.holds:
            for r in h.runs:
                m = run_metrics(h, replace(r, plant={**r.plant, **plant},
                                           controller={**r.controller, **gains}), t.params_file)
                out["holds"].append({"run": r.name, "load_n": h.load.value, "plant": i + 1,
                                     "peak_to_peak_m": m["peak_to_peak_m"],
                                     "slips_last": m["slips_last"]})
                if m["slips_last"] or not m["peak_to_peak_m"] <= t.hold_peak_to_peak:
                    out["broken"].append(f"hold {h.load.value / 1e3:g} kN, {r.name}: "
                                         f"{m['peak_to_peak_m'] * 1e6:.3g} um peak-to-peak, "
                                         f"{int(m['slips_last'])} slips at the end{on}")
    return out


def metrics_of(t: Tuning, name: str, gains: dict[str, float], plant: dict[str, float]) -> dict:
    """The metrics of a scenario's first run with the gains and plant overrides."""
    run = t.scenarios[name].runs[0]
    run = replace(run, plant={**run.plant, **plant}, controller={**run.controller, **gains})
    return run_metrics(t.scenarios[name], run, t.params_file)


def start_gains(t: Tuning) -> dict[str, float]:
    """The gains the first scenario of the objective runs with (its own values where it sets
    them, else the params file's), inside the bounds."""
    name = next(iter(t.objective))
    base = base_values(t.scenarios[name], t.scenarios[name].runs[0], t.params_file)
    return {k: min(max(base[k], lo), hi) for k, (lo, hi) in t.gains.items()}


def raw_costs(t: Tuning, gains: dict[str, float]) -> dict[tuple[str, str], float]:
    """Each (scenario, metric) averaged over the plants; inf for a failed run."""
    sums: dict[tuple[str, str], float] = {}
    for plant in t.plants:
        for name, weights in t.objective.items():
            try:
                m = metrics_of(t, name, gains, plant)
            except (ValueError, RuntimeError):
                m = dict.fromkeys(weights, math.inf)
            for metric in weights:
                sums[(name, metric)] = sums.get((name, metric), 0.0) + float(m[metric])
    return {k: v / len(t.plants) for k, v in sums.items()}


@dataclass(frozen=True)
class Objective:
    """J(x) for the optimiser: x the gains in the order of `t.gains` (picklable)."""

    t: Tuning
    reference: dict[tuple[str, str], float]  # the costs of the starting gains

    def gains(self, x) -> dict[str, float]:
        return dict(zip(self.t.gains, map(float, x), strict=True))

    def __call__(self, x) -> float:
        broken = len(robustness(self.t, self.gains(x))["broken"]) if (
            self.t.holds or self.t.margins) else 0
        if broken:  # fragile: worse than any robust gains, the more so the more it breaks
            return PENALTY * sum(w for ws in self.t.objective.values() for w in ws.values()) * broken
        costs = raw_costs(self.t, self.gains(x))
        total = 0.0
        for (name, metric), value in costs.items():
            w = self.t.objective[name][metric]
            ref = self.reference[(name, metric)]
            total += w * (value / ref if math.isfinite(value) and ref > 0 else PENALTY)
        return total


def tune(t: Tuning, mapper=map, echo=None) -> dict[str, Any]:
    """Differential evolution from `start_gains`; the best gains, the objective before (= the
    sum of the weights) and after, and the evaluations."""
    start = start_gains(t)
    reference = raw_costs(t, start)
    bad = [f"{n}.{m}" for (n, m), v in reference.items() if not (math.isfinite(v) and v > 0)]
    if bad:
        raise StudyError(f"the starting gains give no finite positive {bad}: nothing to scale by")
    f = Objective(t, reference)
    x0 = np.array([start[k] for k in t.gains])

    def progress(intermediate_result):
        if echo is not None:
            echo(f"  generation: J = {intermediate_result.fun:.4f} at "
                 + ", ".join(f"{k} {v:.4g}" for k, v in f.gains(intermediate_result.x).items()),
                 flush=True)

    result = differential_evolution(
        f, list(t.gains.values()), x0=x0, maxiter=t.maxiter, popsize=t.popsize, seed=t.seed,
        polish=False, updating="deferred", workers=mapper, callback=progress, tol=1e-3)
    best = f.gains(result.x)
    return {"gains": best, "objective_before": sum(
                w for weights in t.objective.values() for w in weights.values()),
            "objective_after": float(result.fun), "evaluations": int(result.nfev), "start": start,
            "robustness": {"start": robustness(t, start), "tuned": robustness(t, best)}}
