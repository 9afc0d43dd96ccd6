"""The position command's way to the PID: limited in rate and acceleration, as a drive's
command input is.

A step command (`ros2 topic pub` of a new position) asks the piston to go at once; at the
actuator's rate limit the PID's proportional band (270 V / kp: 7 mm with the default gains)
is shorter than the distance the motor's inertia needs to stop under the current limit, and a
45 mm step overshot by 4.5 mm. The shaped command moves at most `rate` (m/s), speeds up and
slows down at most `accel` (m/s^2) and brakes on the curve v = sqrt(2 a |e|) (its discrete
form), so it arrives at rest; the piston follows it closely. The scripted setpoints (the
paper's test signals) are not shaped. 0 turns a limit off.
"""

from __future__ import annotations

import math


class CommandShaper:
    def __init__(self, rate: float, accel: float) -> None:
        self.rate, self.accel = rate, accel
        self.position: float | None = None  # the shaped command (m) and its rate (m/s)
        self.velocity = 0.0

    @property
    def active(self) -> bool:
        return self.rate > 0 or self.accel > 0

    def reset(self, position: float) -> None:
        """Start from `position` at rest (the piston's, when a run starts)."""
        self.position, self.velocity = position, 0.0

    def update(self, target: float, dt: float) -> float:
        """The shaped command after dt s towards `target`."""
        if not self.active or self.position is None or dt <= 0:
            self.position = target if self.position is None or not self.active else self.position
            return self.position
        error = target - self.position
        top = self.rate if self.rate > 0 else math.inf
        if self.accel > 0:
            step = self.accel * dt * dt  # the braking curve of the discrete steps
            top = min(top, self.accel * dt * (math.sqrt(2.0 * abs(error) / step + 0.25) - 0.5))
            wanted = math.copysign(top, error)
            change = self.accel * dt
            self.velocity += min(max(wanted - self.velocity, -change), change)
        else:
            self.velocity = min(max(error / dt, -top), top)
        step = self.velocity * dt
        if abs(step) >= abs(error) and (step > 0) == (error > 0):  # there: at rest on it
            self.position, self.velocity = target, 0.0
        else:
            self.position += step
        return self.position
