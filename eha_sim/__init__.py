"""The EHA virtual actuator. The core, pure Python without ROS: the paper's model (model), its
solvers and the plant object (solvers), headless experiments (experiments). On top: bags
(bags), the ROS 2 nodes (nodes) and the `eha` command line with its benchmarks (tools).
Dependencies run one way, B after A may import A: errors (the one errors module, EhaError and
its kinds) <- model, solvers, experiments (the core) and eha_msgs_py (the contract, which
imports none of them) <- bags <- nodes <- tools (tests/unit/test_layers.py)."""

from eha_sim.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "eha_sim.errors": ("EhaError",),
    "eha_sim.model": ("EhaParams", "ParameterError", "load_params"),
    "eha_sim.solvers": ("EhaPlant", "IntegrationError", "PlantState"),
})
