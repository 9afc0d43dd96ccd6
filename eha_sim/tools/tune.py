"""`eha tune`: controller gains tuned on Dask, written into a params file the nodes load.

Each generation of the differential evolution is one Dask map over its candidates (a local
cluster by default, `scheduler` for an existing one). The output is the params file given (or
config/eha.yaml) with the tuned gains in its `eha_controller` section; the scenarios of the
objective are then run from that file and their paper claims checked.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from eha_sim.experiments import claims, evaluate, run_scenario
from eha_sim.experiments.tuning import Tuning, tune
from eha_sim.model.params import write_ros_file
from eha_sim.tools.study import dask_client


def run_tune(tune_file, out, scheduler=None, workers=None, params_file=None,
             scenarios_file=None, echo=print) -> dict:
    echo(f"tune {tune_file}: checking it on the starting gains' runs", flush=True)
    t = Tuning.load(tune_file, params_file, scenarios_file)
    echo(f"tuning {list(t.gains)} for {t.objective} over {len(t.plants)} plant(s), "
         f"{t.maxiter} generations of {t.popsize * len(t.gains)}", flush=True)
    with dask_client(scheduler, workers) as client:
        result = tune(t, lambda f, xs: client.gather(client.map(f, list(xs), pure=False)), echo)
    for when, r in result["robustness"].items():
        echo(f"{when}: " + describe(r), flush=True)
    result["claims"] = {}
    if result["robustness"]["tuned"]["broken"]:
        return result  # refused: no candidate kept every bound; no file written
    out = Path(out)
    write_ros_file(params_file, out, "eha_controller", result["gains"],
                   "Written by `eha tune`: the params file with the tuned eha_controller gains.")
    for name, s in t.scenarios.items():  # from the written file, as it is, with the tuned gains
        # over what the scenario itself sets
        s = replace(s, controller={**s.controller, **result["gains"]})
        result["claims"][name] = claims(s, evaluate(s, run_scenario(s, out)))
    return result


def describe(r: dict) -> str:
    """One line of robustness figures: each law's margins, the holds, what is broken."""
    parts = [f"{law.replace('_', '-')}: sensitivity peak {m['sensitivity_peak']:.2f}, gain margin "
             f"{m['gain_margin_db']:.1f} dB, phase margin {m['phase_margin_deg']:.0f} deg"
             for law, m in r["margins"].items()]
    if r["holds"]:
        worst = max(r["holds"], key=lambda h: h["peak_to_peak_m"])
        parts.append(f"holds: {len(r['holds'])} runs, worst {worst['peak_to_peak_m'] * 1e6:.3g} um "
                     f"peak-to-peak ({worst['run']}, {worst['load_n'] / 1e3:g} kN), "
                     f"{int(sum(h['slips_last'] for h in r['holds']))} slips at the end")
    return "; ".join(parts) + ("; BREAKS " + "; ".join(r["broken"]) if r["broken"] else "")
