"""The model stepped in time: the embedded Rosenbrock integrator (rosenbrock) inside the plant
object every user steps (plant: EhaPlant, PlantState), the conventional linear model stepped
exactly by its matrix exponential (linear) and the scipy Radau reference the benchmark checks
against (radau). `make_plant` picks the plant of a model name."""


from eha_sim.solvers.linear import LinearEhaPlant, linearise
from eha_sim.solvers.plant import EhaPlant, IntegrationError, PlantState

__all__ = [
    "EhaPlant", "IntegrationError", "LinearEhaPlant", "PLANT_CLASSES", "PlantState",
    "linearise", "make_plant",
]

PLANT_CLASSES = {"nonlinear": EhaPlant, "linear": LinearEhaPlant}


def make_plant(model: str, params, initial=None) -> EhaPlant:
    """The plant of a model name (one of eha_sim.model.params.PLANT_MODELS)."""
    return PLANT_CLASSES[model](params, initial)
