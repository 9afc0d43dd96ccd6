"""Experiments on the headless core: time profiles (profiles), the closed loop of a plant and a
controller (closed_loop), the paper's scenarios of config/scenarios.yaml (scenarios) and their
measures and claims (metrics)."""


from eha_sim.experiments.closed_loop import Trajectory, run_closed_loop
from eha_sim.experiments.metrics import MEASURES, claims, evaluate
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import (
    Run,
    Scenario,
    build,
    controller_config,
    load_scenarios,
    run_scenario,
)

__all__ = [
    "MEASURES", "Profile", "Run", "Scenario", "Trajectory", "build", "claims", "controller_config",
    "evaluate", "load_scenarios", "run_closed_loop", "run_scenario",
]
