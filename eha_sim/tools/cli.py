"""`eha`: the project's command line.

    eha scenario [NAME ...|all]   run the paper's scenarios headless and print their metrics
    eha ros [NAME ...|all]        the same with the three nodes as processes over ROS 2 topics
    eha bags                       record the reference bags (bags/) anew, over ROS
    eha report                     the paper's figures (PNG) from the bags
    eha soak [--seconds S]         random inputs and a killed controller, real time, across processes
    eha bench                      speed and accuracy of the headless core (name=value lines)
    eha datasheet                  frequency response, dynamic stiffness and limits of the actuator
    eha study FILE                 a parameter sweep or Monte Carlo study on Dask
    eha tune FILE                  controller gains tuned for an objective, on Dask
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from eha_sim.errors import EhaError, ScenarioError
from eha_sim.experiments import claims, evaluate, load_scenarios, run_scenario
from eha_sim.tools.signals import ctrl_c_kept

UNITS = (("_pct", "%", 1.0), ("_mps", "mm/s", 1e3), ("_m", "mm", 1e3), ("_pa", "MPa", 1e-6),
         ("_rad_s", "rad/s", 1.0), ("_s", "s", 1.0))


def _fmt(key: str, value: float) -> str:
    for suffix, unit, scale in UNITS:
        if key.endswith(suffix):
            return f"{key[: -len(suffix)]} = {value * scale:.4g} {unit}"
    return f"{key} = {value:.4g}"


def _source(s) -> str:
    """Whose claim a scenario checks: the paper's (its figures), or this project's."""
    return "paper" if s.figure.startswith("Fig") else "claim"


def _label(name: str, s) -> str:
    """A scenario's name with its figure, if it names one."""
    return f"{name} ({s.figure})" if s.figure else name


def _select(scenarios: dict, names: list[str], default: list[str]) -> list[str]:
    """Scenario names asked for (dashes allowed; `all`); ValueError naming the unknown ones."""
    names = [n.replace("-", "_") for n in (names or default)]
    if names == ["all"]:
        return list(scenarios)
    unknown = [n for n in names if n not in scenarios]
    if unknown:
        raise ScenarioError(f"unknown scenario(s) {unknown}; known: {list(scenarios)}")
    return names


def cmd_scenario(args: argparse.Namespace) -> int:
    scenarios = load_scenarios(args.scenarios)
    names = _select(scenarios, args.names, ["all"])
    report, failed = {}, 0
    for name in names:
        s = scenarios[name]
        t0 = time.perf_counter()
        metrics = evaluate(s, run_scenario(s, args.params))
        wall = time.perf_counter() - t0
        checked = claims(s, metrics)
        failed += sum(not ok for _, ok in checked)
        report[name] = {"metrics": metrics, "claims": dict(checked)}
        if not args.json:
            print(f"== {_label(name, s)}: {s.title or s.kind}  [{wall:.1f} s wall]")
            for run, values in metrics.items():
                print(f"  {run}: " + "; ".join(_fmt(k, v) for k, v in values.items()))
            for text, ok in checked:
                print(f"  {_source(s)}: {text}: {'holds' if ok else 'DOES NOT HOLD'}")
    if args.json:
        print(json.dumps(report, indent=2))
    return 1 if failed else 0


def cmd_ros(args: argparse.Namespace) -> int:
    from eha_sim.bags.reference import run_bag_name
    from eha_sim.experiments import MEASURES
    from eha_sim.tools.ros_run import missing, run_over_ros

    scenarios = load_scenarios(args.scenarios)
    names = _select(scenarios, args.names, ["step_load"])
    failed = 0
    for name in names:
        s = scenarios[name]
        headless = run_scenario(s, args.params)
        print(f"== {_label(name, s)} over ROS 2 topics, nodes as processes, lockstep")
        metrics = {}
        for run in s.runs:
            record = Path(args.record) / run_bag_name(name, run.name) if args.record else None
            if record is not None and record.exists():
                shutil.rmtree(record)
            tr, rtf, held = run_over_ros(s, run, args.params, record=record)
            silent = held.pop("silent")
            lacking = missing(held, silent)
            ref = headless[run.name]
            k = np.rint(tr["t"] / s.control_period).astype(int)  # tick of each received sample
            complete = len(k) == len(ref["t"]) - silent.get("probe", 0)
            if complete:  # the measures of a run with ticks missing would not be the run's
                metrics[run.name] = MEASURES[s.kind](s, tr)
                print(f"  {run.name}: " + "; ".join(_fmt(k, v) for k, v in metrics[run.name].items()))
            diff = float(np.nanmax(np.abs(tr["position"] - ref["position"][k]))) if len(k) else np.nan
            first = f" ({tr['t'][0]:.3f} to {tr['t'][-1]:.3f} s)" if len(k) and not complete else ""
            print(f"  {run.name}: {len(k)} of {len(ref['t'])} ticks received{first}, {rtf:.2f}x real "
                  f"time; max |x_ros - x_headless| = {diff:.3g} m")  # NaN: dropped
            print(f"  {run.name}: held of the plant's {held['plant']} ticks: " + ", ".join(
                f"{t.removeprefix('/eha/')} {n}" for t, n in held.items() if t != "plant")
                  + f"; missing: {lacking or 'none'}")
            failed += bool(lacking) or not complete
        if len(metrics) < len(s.runs):
            print(f"  {_source(s)}: not checked: a run over ROS lacks ticks")
            continue
        for text, ok in claims(s, metrics):
            failed += not ok
            print(f"  {_source(s)}: {text}: {'holds' if ok else 'DOES NOT HOLD'}")
    return 1 if failed else 0


def cmd_bags(args: argparse.Namespace) -> int:
    from eha_sim.tools.ros_run import make_reference_bags

    for name, path in make_reference_bags(args.out).items():
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f"{name}: {path} ({size / 1024:.0f} KiB)")
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from eha_sim.bags.recovery import recover

    dest, counts, torn = recover(args.bag, args.out)
    print(f"{dest}: {sum(counts.values())} messages {counts}; {torn} bytes of a torn last "
          "record dropped")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from eha_sim.tools.report import make_figures

    for path in make_figures(args.out, args.bags):
        print(path)
    return 0


def cmd_soak(args: argparse.Namespace) -> int:
    from eha_sim.tools.soak import run_soak

    out = run_soak(args.seconds)
    for key, value in out.items():
        print(f"{key}={value}", flush=True)
    return 0 if out["passed"] else 1


def cmd_bench(args: argparse.Namespace) -> int:
    from eha_sim.tools.bench import run_bench

    for key, value in run_bench(reference=not args.no_reference).items():
        print(f"{key}={value}", flush=True)
    if not args.no_ros:
        from eha_sim.tools.ros_bench import run_ros_bench

        for key, value in run_ros_bench().items():
            print(f"{key}={value}", flush=True)
    return 0


def _setting(text: str) -> tuple[str, object]:
    """KEY=VALUE of --set, the value read as YAML (a number, a list; 1e-3 is a number)."""
    from eha_sim.model.params import read_yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r}: must be KEY=VALUE")
    try:
        return key, read_yaml(value)
    except Exception:  # noqa: BLE001 - any YAML error: a clear refusal
        raise argparse.ArgumentTypeError(f"{text!r}: the value is not YAML") from None


def cmd_datasheet(args: argparse.Namespace) -> int:
    from eha_sim.tools.datasheet import run_datasheet

    result = run_datasheet(args.out, args.params, args.controller, args.spec, dict(args.set),
                           args.workers)
    print(f"datasheet: {Path(args.out) / 'datasheet.md'} ({result['wall_s']:.1f} s)")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from eha_sim.tools.study import StudyInterrupted, run_study

    out = Path(args.out or Path("studies") / Path(args.file).stem)
    try:
        r = run_study(args.file, out, args.scheduler, args.workers, args.params, args.scenarios)
    except StudyInterrupted as exc:
        print(exc, file=sys.stderr)
        return 130  # as a shell reports a Ctrl-C
    except KeyboardInterrupt:  # before the runs (the nominal, the cluster's start) or after
        from eha_sim.tools.study import stored_rows

        print(f"study: interrupted, {len(stored_rows(out))} runs stored in {out / 'runs'}; the "
              "same command runs the rest", file=sys.stderr)
        return 130
    print(f"study {r['study']}: {r['runs']} runs ({r['ran']} run now, {r['stored_before']} "
          f"stored before, {r['failed']} failed); yield {r['yield']:.1%}; {out / 'summary.md'}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from eha_sim.tools.tune import run_tune

    r = run_tune(args.file, args.out, args.scheduler, args.workers, args.params, args.scenarios)
    print(f"objective {r['objective_before']:.4f} -> {r['objective_after']:.4f} in "
          f"{r['evaluations']} evaluations; gains " + ", ".join(
              f"{k} {r['start'][k]:.5g} -> {v:.5g}" for k, v in r["gains"].items()))
    if r["robustness"]["tuned"]["broken"]:
        print("refused: no gains within the bounds keep the tune file's margins and holds "
              "(tuned: " + "; ".join(r["robustness"]["tuned"]["broken"]) + "); nothing written",
              file=sys.stderr)
        return 1
    failed = 0
    for name, checked in r["claims"].items():
        for text, ok in checked:
            failed += not ok
            print(f"  {name}, paper: {text}: {'holds' if ok else 'DOES NOT HOLD'}")
    print(f"params file: {args.out}")
    return 1 if failed else 0


def cmd_fit(args: argparse.Namespace) -> int:
    from eha_sim.tools.fit import run_fit

    free = [k.strip() for k in args.free.split(",") if k.strip()]
    r = run_fit(args.bag, free, args.params, args.out, args.figure, args.actuator,
                args.segment, args.settle)
    print(f"{'parameter':<26} {'start':>11} {'fitted':>11}   95 % interval")
    for e in r.estimates:
        print(f"{e.key:<26} {e.start:>11.5g} {e.value:>11.5g}   [{e.low:.5g}, {e.high:.5g}]"
              + (f"   {e.note}" if e.note else ""))
    print("residual RMS, start -> fitted: " + ", ".join(
        f"{k} {r.rms_before[k]:.3g} -> {r.rms_after[k]:.3g}" for k in r.rms_after))
    for w in r.warnings:
        print(f"warning: {w}")
    print(f"{r.evaluations} replays; params file: {args.out}"
          + (f"; figure: {args.figure}" if args.figure else ""))
    return 0


def _positive(text: str) -> int:
    """A whole number >= 1 (of worker processes)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= 1")
    return value


def _on_dask(parser: argparse.ArgumentParser) -> None:
    """The options of the commands that run on Dask over the scenarios."""
    parser.add_argument("--scheduler", help="an existing Dask scheduler, tcp://host:8786 "
                        "(default: a local cluster, one worker process per core)")
    parser.add_argument("--workers", type=_positive, help="worker processes of the local cluster")
    parser.add_argument("--params", help="ROS params file (default: config/eha.yaml)")
    parser.add_argument("--scenarios", help="scenarios file (default: config/scenarios.yaml)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="eha", description="EHA virtual actuator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sc = sub.add_parser("scenario", help="run the paper's scenarios headless")
    sc.add_argument("names", nargs="*", help="scenario names, or all (default)")
    sc.add_argument("--params", help="ROS params file (default: config/eha.yaml)")
    sc.add_argument("--scenarios", help="scenarios file (default: config/scenarios.yaml)")
    sc.add_argument("--json", action="store_true", help="print the metrics as JSON")
    sc.set_defaults(func=cmd_scenario)
    ro = sub.add_parser("ros", help="run scenarios with the nodes as processes over ROS 2 topics")
    ro.add_argument("names", nargs="*", help="scenario names, or all (default: step_load)")
    ro.add_argument("--params", help="ROS params file (default: config/eha.yaml)")
    ro.add_argument("--scenarios", help="scenarios file (default: config/scenarios.yaml)")
    ro.add_argument("--record", help="record each run into a bag in this folder")
    ro.set_defaults(func=cmd_ros)
    bg = sub.add_parser("bags", help="record the reference bags of config/bags.yaml anew")
    bg.add_argument("--out", help="folder of the bags (default: the project's bags/)")
    bg.set_defaults(func=cmd_bags)
    rc = sub.add_parser("recover", help="a readable bag from one whose recorder was killed")
    rc.add_argument("bag", help="the bag folder (or its .mcap file)")
    rc.add_argument("--out", help="the new bag (default: <bag>_recovered)")
    rc.set_defaults(func=cmd_recover)
    rp = sub.add_parser("report", help="the paper's figures as PNG files, from the bags")
    rp.add_argument("--bags", help="folder of the bags (default: the project's bags/)")
    rp.add_argument("--out", default="figures", help="folder of the PNG files (default: ./figures)")
    rp.set_defaults(func=cmd_report)
    so = sub.add_parser("soak", help="real-time loop with random inputs and injected faults")
    so.add_argument("--seconds", type=float, default=float(os.environ.get("SOAK_SECONDS", 180)),
                    help="length of the run (default: $SOAK_SECONDS or 180)")
    so.set_defaults(func=cmd_soak)
    be = sub.add_parser("bench", help="speed and accuracy of the headless core")
    be.add_argument("--no-reference", action="store_true", help="skip the slow reference run")
    be.add_argument("--no-ros", action="store_true", help="only the headless core")
    be.set_defaults(func=cmd_bench)
    ds = sub.add_parser("datasheet", help="frequency response, dynamic stiffness and limits")
    ds.add_argument("--params", help="ROS params file of the plant and the controller "
                    "(default: config/eha.yaml)")
    ds.add_argument("--controller", choices=("fixed", "gain_variable"),
                    help="the PID mode (default: the params file's)")
    ds.add_argument("--spec", help="what is measured (default: config/datasheet.yaml)")
    ds.add_argument("--set", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the spec (repeatable)")
    ds.add_argument("--out", default="datasheet", help="output folder (default: ./datasheet)")
    ds.add_argument("--workers", type=_positive, help="processes (default: one per core)")
    ds.set_defaults(func=cmd_datasheet)
    st = sub.add_parser("study", help="a parameter sweep or Monte Carlo study, on Dask")
    st.add_argument("file", help="the study file (example: config/studies/tolerance.yaml)")
    st.add_argument("--out", help="output folder (default: ./studies/<study name>)")
    _on_dask(st)
    st.set_defaults(func=cmd_study)
    tu = sub.add_parser("tune", help="controller gains tuned for an objective, on Dask")
    tu.add_argument("file", help="the tune file (example: config/studies/tune_step_load.yaml)")
    tu.add_argument("--out", default="tuned.yaml", help="the params file written (default: "
                    "./tuned.yaml)")
    _on_dask(tu)
    tu.set_defaults(func=cmd_tune)
    ft = sub.add_parser("fit", help="plant parameters estimated from a recorded bag")
    ft.add_argument("bag", help="a bag of the contract's topics (a real or a virtual actuator)")
    ft.add_argument("--free", required=True, help="the eha_plant keys to fit, comma-separated "
                    "(e.g. viscous_friction,bulk_modulus)")
    ft.add_argument("--params", help="the params file to start from (default: config/eha.yaml)")
    ft.add_argument("--out", default="fitted.yaml", help="the params file written (default: "
                    "./fitted.yaml)")
    ft.add_argument("--figure", help="a PNG of the measured and the fitted signals")
    ft.add_argument("--actuator", help="the actuator's namespace in a bag of several")
    ft.add_argument("--segment", type=float, default=0.2,
                    help="seconds replayed from each measured state (default: 0.2)")
    ft.add_argument("--settle", type=float, default=0.01,
                    help="seconds of each segment not compared (default: 0.01)")
    ft.set_defaults(func=cmd_fit)
    args = ap.parse_args(argv)
    try:
        with ctrl_c_kept():  # a Ctrl-C while numba loads the compiled model is not swallowed
            return args.func(args)
    except (EhaError, OSError) as exc:  # bad input or a file; anything else is a bug
        print(f"eha: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"eha {args.cmd}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
