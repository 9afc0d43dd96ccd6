"""The EHA model of the paper as a pure-Python core (no ROS): parameters, sub-models, plant."""

from .params import EhaParams, ParameterError, load_params
from .plant import EhaPlant, IntegrationError, PlantState

__all__ = ["EhaParams", "EhaPlant", "IntegrationError", "ParameterError", "PlantState", "load_params"]
