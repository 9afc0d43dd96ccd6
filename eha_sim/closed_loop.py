"""Headless closed loop: plant + position controller + setpoint and load profiles.

Per control tick k (t_k = k dt): the controller reads the plant state at t_k and the setpoint
at t_k; the plant then advances to t_(k+1) with that voltage and the load at t_k held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eha_controller import PositionController

from .plant import EhaPlant
from .profiles import Profile

# Columns of a Trajectory, sampled at each tick (before the step) and at the end.
COLUMNS = ("t", "setpoint", "position", "velocity", "p1", "p2", "p_acc", "current",
           "motor_speed", "voltage", "force", "kv")


@dataclass
class Trajectory:
    """One run's signals, one numpy array per column, SI units."""

    data: dict[str, np.ndarray]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def window(self, t0: float, t1: float) -> np.ndarray:
        t = self.data["t"]
        return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def run_closed_loop(plant: EhaPlant, controller: PositionController, setpoint: Profile,
                    load: Profile, duration: float, dt: float) -> Trajectory:
    """Run for `duration` s at control period `dt` s and return the sampled trajectory."""
    n = int(round(duration / dt))
    out = {c: np.empty(n + 1) for c in COLUMNS}
    t0 = plant.time
    voltage = force = 0.0
    for k in range(n + 1):
        t = t0 + k * dt
        s = plant.state
        sp = setpoint(t)
        if k < n:
            voltage = controller.update(sp, s.position, s.velocity, dt)
            force = load(t)
        row = (t, sp, s.position, s.velocity, s.p1, s.p2, s.p_acc, s.current, s.motor_speed,
               voltage, force, controller.kv)
        for c, v in zip(COLUMNS, row):
            out[c][k] = v
        if k < n:
            plant.step(dt, voltage, force)
    return Trajectory(out)
