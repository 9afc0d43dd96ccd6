"""Headless closed loop: plant + position controller + setpoint and load profiles.

Per control tick k (t_k = k dt): the controller reads the plant state at t_k and the setpoint
at t_k; the plant then advances to t_(k+1) with that voltage and the load at t_k held.

With `faults` (model.faults.FaultState of this plant and sensors), their effect at t_k is
applied before the tick's measurement and step. With `sensors`, the controller reads what
they measure of the state at t_k (as the plant node publishes it); a tick whose joint-state
frame a sensor dropped is not answered: the voltage of the tick before is held (as in
lockstep), and the controller's next step spans both ticks. The measured signals are the
trajectory's `measured_<channel>` columns (NaN where dropped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eha_controller import PositionController
from eha_sim.experiments.profiles import Profile
from eha_sim.model.assembled import StateIndex
from eha_sim.model.faults import FaultState
from eha_sim.model.sensors import CHANNELS, PISTON_CHANNELS, Sensors, true_values
from eha_sim.solvers.plant import EhaPlant

# Columns of a Trajectory, sampled at each tick (before its step) and once at the end; the
# inputs (voltage, force, kv) of the last sample repeat those of the tick before.
COLUMNS = ("t", "setpoint", "position", "velocity", "p1", "p2", "p_acc", "current",
           "motor_speed", "motor_angle", "acc_oil_volume", "voltage", "force", "kv")
_STATE_COLUMNS = {"current": StateIndex.CURRENT, "motor_speed": StateIndex.SPEED,
                  "motor_angle": StateIndex.ANGLE, "position": StateIndex.POSITION,
                  "velocity": StateIndex.VELOCITY, "p1": StateIndex.P1, "p2": StateIndex.P2,
                  "acc_oil_volume": StateIndex.ACC_OIL}


@dataclass
class Trajectory:
    """One run's signals, one numpy array per column of COLUMNS, SI units."""

    data: dict[str, np.ndarray]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Mask of the samples with t0 <= t <= t1."""
        t = self.data["t"]
        return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def tick_times(plant: EhaPlant, n: int, dt: float) -> np.ndarray:
    """The times of ticks 0..n as the nodes see them: integer nanoseconds of the stamps,
    times 1e-9."""
    return plant.time + np.arange(n + 1) * round(dt * 1e9) * 1e-9


def run_closed_loop(plant: EhaPlant, controller: PositionController, setpoint: Profile,
                    load: Profile, duration: float, dt: float,
                    sensors: Sensors | None = None, faults: FaultState | None = None
                    ) -> Trajectory:
    """Run for `duration` s at control period `dt` s and return the sampled trajectory."""
    if sensors is not None or faults is not None:
        return _measured_loop(plant, controller, setpoint, load, duration, dt,
                              sensors or Sensors({}, dt), faults)
    n = int(round(duration / dt))
    t = tick_times(plant, n, dt)
    ys = np.empty((n + 1, len(StateIndex)))
    rows = []  # setpoint, voltage, force, kv
    y = plant.y_view
    position, velocity = int(StateIndex.POSITION), int(StateIndex.VELOCITY)
    for k, tk in enumerate(t[:n].tolist()):  # Python floats and ints: the loop is hot
        ys[k] = y
        sp = setpoint(tk)
        voltage = controller.update(sp, y[position], y[velocity], dt)
        force = load(tk)
        rows.append((sp, voltage, force, controller.kv))
        plant.step(dt, voltage, force)
    ys[n] = y
    rows.append(rows[-1] if n else (setpoint(t[0]), 0.0, load(t[0]), 1.0))
    return _trajectory(plant, t, ys, rows, setpoint)


def _trajectory(plant: EhaPlant, t: np.ndarray, ys: np.ndarray, rows: list, setpoint: Profile
                ) -> Trajectory:
    n = len(t) - 1
    inputs = np.array(rows, dtype=float).reshape(n + 1, 4)
    inputs[n, 0] = setpoint(t[n])
    data = {"t": t, "setpoint": inputs[:, 0], "voltage": inputs[:, 1], "force": inputs[:, 2],
            "kv": inputs[:, 3]}
    data.update({name: ys[:, i].copy() for name, i in _STATE_COLUMNS.items()})
    data["p_acc"] = plant.p_acc(data["acc_oil_volume"])
    return Trajectory(data)


def _measured_loop(plant: EhaPlant, controller: PositionController, setpoint: Profile,
                   load: Profile, duration: float, dt: float, sensors: Sensors,
                   faults: FaultState | None) -> Trajectory:
    """run_closed_loop with the controller on the sensors' signals, the faults applied."""
    n = int(round(duration / dt))
    dt_ns = round(dt * 1e9)
    t = tick_times(plant, n, dt)
    ys = np.empty((n + 1, len(StateIndex)))
    measured = np.full((n + 1, len(CHANNELS)), np.nan)
    true_p_acc = np.empty(n + 1)
    rows = []
    y = plant.y_view
    voltage, answered = 0.0, None  # the voltage held, the tick last answered
    for k, tk in enumerate(t.tolist()):
        if faults is not None:
            faults.apply(tk)
        ys[k] = y
        true = true_values(plant.state)
        true_p_acc[k] = true["p_acc"]
        m = sensors.measure(true, tk)
        measured[k] = [np.nan if m[c] is None else m[c] for c in CHANNELS]
        if k == n:
            break
        sp = setpoint(tk)
        if all(m[c] is not None for c in PISTON_CHANNELS):
            step = dt if answered is None else controller.step_over(
                (k - answered) * dt_ns * 1e-9, dt)
            voltage = controller.update(sp, m["position"], m["velocity"], step)
            answered = k
        force = load(tk)
        rows.append((sp, voltage, force, controller.kv))
        plant.step(dt, voltage, force)
    rows.append(rows[-1] if n else (setpoint(t[0]), 0.0, load(t[0]), 1.0))
    tr = _trajectory(plant, t, ys, rows, setpoint)
    tr.data.update({f"measured_{c}": measured[:, i] for i, c in enumerate(CHANNELS)})
    tr.data["p_acc"] = true_p_acc  # as it was at each tick (a fault may have changed eq. 5)
    return tr

