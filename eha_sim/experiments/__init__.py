"""Experiments on the headless core: time profiles (profiles), the closed loop of a plant and a
controller (closed_loop), the paper's scenarios of config/scenarios.yaml (scenarios) and their
measures and claims (metrics)."""


from eha_sim.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "eha_sim.experiments.closed_loop": ("Trajectory", "run_closed_loop"),
    "eha_sim.experiments.metrics": ("MEASURES", "claims", "evaluate"),
    "eha_sim.experiments.profiles": ("Profile",),
    "eha_sim.experiments.scenarios": ("Run", "Scenario", "build", "controller_config",
                                      "load_scenarios", "run_scenario"),
})
