"""Position controllers for the EHA (pure Python, no ROS): fixed PID and gain-variable PID."""

from .pid import GainError, PidConfig, PositionController, gain_factor

__all__ = ["GainError", "PidConfig", "PositionController", "gain_factor"]
