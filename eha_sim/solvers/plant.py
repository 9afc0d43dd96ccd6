"""The plant object the nodes, the scenarios and the tests use: `EhaPlant(params).step(...)`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import eha_sim.model.assembled as model
from eha_sim.errors import IntegrationError, ParameterError
from eha_sim.model.assembled import N_STATES, StateIndex
from eha_sim.model.params import EhaParams, pack
from eha_sim.model.refeeding import low_pressure_side
from eha_sim.solvers.rosenbrock import REJECTED, RHS_CALLS, STEPS, integrate, integrate_ticks

# Error control of the integrator: relative tolerance and per-state absolute tolerance
# (A, rad/s, rad, m, m/s, Pa, Pa, m^3). Stick-slip makes the trajectory sensitive: the
# pressure at breakaway decides when the piston slips, so pressures are held to 0.01 Pa.
# With these values the position stays within ~0.4 um of a tight-tolerance reference over
# the step-and-load scenario (the benchmark prints it); ten times looser gives ~3 um.
RTOL = 1e-8
ATOL = np.array([1e-6, 1e-5, 1e-5, 1e-11, 1e-10, 0.01, 0.01, 1e-14])
MAX_STEPS_PER_CALL = 200_000

CONDITION_NAMES = {
    model.CURRENT_LIMITED: "current_limited",
    model.VOLTAGE_SATURATED: "voltage_saturated",
    model.END_STOP: "end_stop",
    model.CAVITATION: "cavitation",
    model.CHECK_VALVE_OPEN: "check_valve_open",
    model.RELIEF_OPEN: "relief_open",
}



@dataclass(frozen=True, slots=True)
class PlantState:
    """Named plant state at `time` (s). SI units; pressures absolute."""

    time: float
    current: float  # A
    motor_speed: float  # rad/s
    motor_angle: float  # rad
    position: float  # m
    velocity: float  # m/s
    p1: float  # Pa, chamber 1
    p2: float  # Pa, chamber 2
    p_acc: float  # Pa, accumulator (the case pressure without refeeding)
    acc_oil_volume: float  # m^3, int Q_ac dt

    def vector(self) -> np.ndarray:
        """The state vector in the order of `model.S`."""
        return np.array([self.current, self.motor_speed, self.motor_angle, self.position,
                         self.velocity, self.p1, self.p2, self.acc_oil_volume])


class EhaPlant:
    """The nonlinear EHA of the paper, advanced one control tick at a time.

    `initial` is a PlantState (or a state vector) to start from; default: at rest with both
    chambers at the accumulator pressure. Inputs are held over each `step` (zero-order hold).
    """

    def __init__(self, params: EhaParams, initial: PlantState | np.ndarray | None = None,
                 *, rtol: float = RTOL, atol: np.ndarray = ATOL) -> None:
        self.params = params
        self._p, self._table = pack(params)
        if initial is None:
            y = model.initial_state(self._p)
        elif isinstance(initial, PlantState):
            y = initial.vector()
        else:
            y = np.array(initial, dtype=float)
        if y.shape != (N_STATES,) or not np.all(np.isfinite(y)):
            raise ParameterError(f"initial state must be {N_STATES} finite values, got {y!r}")
        self._y = y
        self._t = 0.0 if not isinstance(initial, PlantState) else initial.time
        self._u = np.zeros(2)
        self._h = 1e-5
        self._rtol = rtol
        self._atol = np.asarray(atol, dtype=float)
        self.stats = np.zeros(3, dtype=np.int64)

    def step(self, dt: float, voltage: float, external_force: float) -> None:
        """Advance by dt (s) with the voltage command (V) and external force (N) held."""
        if not dt > 0:
            raise ParameterError(f"dt={dt!r}: must be > 0 s")
        self._u[0] = voltage
        self._u[1] = external_force
        self._advance(dt)
        self._t += dt

    def replay(self, dt: float, voltages: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Advance tick after tick with each voltage and force held over one tick of dt, in
        compiled code (an open-loop replay of recorded inputs); return the states after each
        tick (rows in the order of `model.S`). IntegrationError if a tick fails: the plant is
        left at that tick's start."""
        inputs = np.column_stack([voltages, forces]).astype(float)
        out = np.empty((len(inputs), N_STATES))
        if type(self)._advance is not EhaPlant._advance:  # another integrator: tick by tick
            for k, (voltage, force) in enumerate(inputs):
                self.step(dt, voltage, force)
                out[k] = self._y
            return out
        h = integrate_ticks(self._y, inputs, self._p, self._table, dt, self._h, self._rtol,
                            self._atol, MAX_STEPS_PER_CALL, self.stats, out)
        done = len(inputs) if h > 0 else int(-h) - 1
        self._t += done * dt
        if done < len(inputs):
            raise IntegrationError(f"integration failed over dt={dt} s at t={self._t} s")
        self._h = h
        self._u[:] = inputs[-1] if len(inputs) else self._u
        return out

    def _advance(self, dt: float) -> None:
        h = integrate(self._y, self._u, self._p, self._table, dt, self._h,
                      self._rtol, self._atol, MAX_STEPS_PER_CALL, self.stats)
        if not h > 0:
            raise IntegrationError(f"integration failed over dt={dt} s at t={self._t} s")
        self._h = h

    @property
    def y(self) -> np.ndarray:
        """A copy of the state vector (order of `model.S`)."""
        return self._y.copy()

    @property
    def y_view(self) -> np.ndarray:
        """The live state vector (read-only view; changes with each step)."""
        v = self._y.view()
        v.flags.writeable = False
        return v

    def p_acc(self, acc_oil_volume: np.ndarray | float) -> np.ndarray | float:
        """Accumulator (or, without refeeding, case) pressure for an oil volume (eq. 5)."""
        v = np.asarray(acc_oil_volume, dtype=float)
        out = np.array([low_pressure_side(x, self._p) for x in v.ravel()]).reshape(v.shape)
        return out if out.ndim else float(out)

    @property
    def time(self) -> float:
        return self._t

    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """The packed parameters and check-valve tables the integrator reads, live: what an
        injected fault writes into (model.faults.FaultState)."""
        return self._p, self._table

    @property
    def position(self) -> float:
        return float(self._y[StateIndex.POSITION])

    @property
    def velocity(self) -> float:
        return float(self._y[StateIndex.VELOCITY])

    @property
    def state(self) -> PlantState:
        y = self._y
        return PlantState(self._t, *(float(v) for v in y[:StateIndex.ACC_OIL]),
                          p_acc=float(low_pressure_side(y[StateIndex.ACC_OIL], self._p)),
                          acc_oil_volume=float(y[StateIndex.ACC_OIL]))

    @property
    def conditions(self) -> frozenset[str]:
        """Physical limits active now, under the last inputs (see CONDITION_NAMES)."""
        bits = model.conditions(self._y, self._u, self._p, self._table)
        return frozenset(name for bit, name in CONDITION_NAMES.items() if bits & bit)

    @property
    def step_stats(self) -> dict[str, int]:
        """Integrator counters since construction."""
        return {"steps": int(self.stats[STEPS]), "rejected": int(self.stats[REJECTED]),
                "rhs_calls": int(self.stats[RHS_CALLS])}
