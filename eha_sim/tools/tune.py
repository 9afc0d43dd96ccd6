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
    out = Path(out)
    write_ros_file(params_file, out, "eha_controller", result["gains"],
                   "Written by `eha tune`: the params file with the tuned eha_controller gains.")
    result["claims"] = {}
    for name, s in t.scenarios.items():  # from the written file, as it is, with the tuned gains
        # over what the scenario itself sets
        s = replace(s, controller={**s.controller, **result["gains"]})
        result["claims"][name] = claims(s, evaluate(s, run_scenario(s, out)))
    return result
