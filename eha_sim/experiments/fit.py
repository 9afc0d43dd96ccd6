"""Parameter estimation from a recorded run: plant parameters by weighted least squares.

The recorded inputs (the voltage command and the external force of each tick) are replayed
through the plant and the recorded measurements (position; pressures, velocity and motor speed
where recorded) are compared with the plant's, each signal's residual divided by its noise
scale. An EHA integrates its flow, so one open-loop replay of a whole run drifts away from the
record whatever the parameters: the replay is cut into segments, each started from the
measured state at its first tick (multiple shooting), and the start position, motor speed and
winding current of each segment are unknowns of the fit too, as offsets with priors of the
size their measurement can be off (`SHOOTING`). The current, rarely measured, comes from the
winding equation driven by the recorded voltage (`Replay.observed_current`). The first
`settle` seconds of each segment are not compared. The free parameters are ratios to their
start values, bounded by their own rules; scipy.optimize.least_squares (trust region
reflective, the offsets' Jacobian columns grouped by their sparsity) solves it (see `fit` for
the two passes). The 95 % intervals come from a cluster-robust sandwich at the optimum with
the starts' measurement noise propagated (`_intervals`); a parameter whose interval is wider
than its value, that the record does not depend on, or that the data cannot tell from another
(|correlation| > 0.95) is flagged, not reported as known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter
from scipy.sparse import lil_matrix
from scipy.stats import t as student_t

from eha_sim.errors import FitError, GridError, IntegrationError, ParameterError
from eha_sim.experiments.ticks import anchor, place_holes, tick_period
from eha_sim.model.assembled import N_STATES, StateIndex
from eha_sim.model.friction import friction_force
from eha_sim.model.jack import end_stop_force
from eha_sim.model.motor import protected_voltage
from eha_sim.model.params import EhaParams, pack
from eha_sim.solvers.plant import EhaPlant

# The signals a fit can compare, with their default noise scales (a typical sensor's noise:
# the weights of the residuals; the intervals use the residuals' own variance).
SIGMA = {"position": 5e-6, "velocity": 1e-3, "p1": 2e4, "p2": 2e4, "motor_speed": 1.0}
NEEDED = ("t", "voltage", "position")  # a record without these cannot be fitted
SMOOTH_S = 0.011  # s, the window the segments' starting states are smoothed over
QUIET = 3.0  # no segment starts where the smoothing misses by more (`_smoothed`)
OBSERVER_S = 0.03  # s of recorded voltage and speed each segment's start current comes from
CORRELATED = 0.95  # |correlation| above which two estimates are flagged as not separable
ROBUST_SCALE = 3.0  # residuals (in noise scales) beyond which the scout counts them less
SCOUT_S = 0.03  # s, the segments of the scout pass
SCOUT_SETTLE_S = 0.01  # s not compared of each (no more: a third of its segment)
OUTLIER = 4.0  # a segment whose misfit is this many times the median is left out
CLIFF = 0.5  # a segment whose derivative in a parameter changes this much with the step's sign
MAX_EXCLUDED = 0.25  # of the segments, at most
MIN_SEGMENTS = 2  # with fewer a record is refused (the intervals' clusters are its segments)
# Evaluations of the joint solve at most: from the scout's parameters and each segment's own
# offsets it has, on the bench's three noise seeds, the uncapped solve's estimates to 0.01 %
# within them; past them it creeps along stick-slip cliffs of the offsets (one seed: 250
# evaluations, 125 s, for the same estimates).
JOINT_NFEV = 40
_RULE_BOUNDS = {"positive": (0.0, math.inf), "nonnegative": (0.0, math.inf)}



@dataclass(frozen=True)
class Record:
    """A recorded run on a uniform tick grid: inputs held over each tick, measured signals."""

    t: np.ndarray  # s, tick times
    voltage: np.ndarray  # V, the command held over each tick
    force: np.ndarray  # N, the external force held over each tick
    measured: dict[str, np.ndarray]  # signal -> samples at the ticks (SIGMA's keys)
    p_acc: np.ndarray | None = None  # Pa, to start each segment's accumulator
    current: np.ndarray | None = None  # A, to start each segment's motor current
    force_every: int = 1  # ticks between the force's samples (held between them)

    @classmethod
    def from_columns(cls, data: dict[str, np.ndarray]) -> Record:
        """From the columns of a Trajectory or of a bag (`bags.reference.trajectories`). With
        `t_ns` (the stamps as integers, from any epoch) the rows are placed on their tick grid
        (`experiments.ticks`), t counts from the first, and a tick without a row (no state
        recorded there) is NaN in every column but the force, which is held. NaN marks what
        a tick lacks (a measurement, a command): the fit leaves it out (`Replay`). A signal
        with no value at any tick (a drive without a velocity sensor) is not recorded."""
        raw, data = data, _applied(data)
        data = {k: v for k, v in data.items() if k in ("t", "t_ns") or not np.isnan(
            np.asarray(v, dtype=float)).all()}
        missing = [k for k in NEEDED if k not in data]
        if missing:
            raise FitError(f"the record has no {', '.join(missing)}: a fit needs the tick times, "
                           "the voltage commands and the measured position")
        if "t_ns" in data:
            ticks, dt = _ticks(data["t_ns"])
        else:
            t = np.asarray(data["t"], dtype=float)
            dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
            if len(t) > 1 and (not dt > 0 or not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9)):
                gap = int(np.argmax(np.abs(np.diff(t) - np.median(np.diff(t)))))
                raise FitError(f"the record's ticks are not evenly spaced: {np.diff(t)[gap]:.6g} s "
                               f"after t={t[gap]:.6g} s; give the stamps (t_ns) to place them")
            ticks = np.arange(len(t))
        n = int(ticks.max()) + 1 if len(ticks) else 0
        if n < 3:
            raise FitError(f"the record has {n} ticks: too short to fit")

        def grid(key):
            out = np.full(n, np.nan)
            out[ticks[ticks >= 0]] = np.asarray(data[key], dtype=float)[ticks >= 0]
            return out

        force = grid("force") if "force" in data else np.zeros(n)
        held = np.maximum.accumulate(np.where(np.isfinite(force), np.arange(n), 0))
        force = np.nan_to_num(force[held])  # held over the ticks without a row
        measured = {k: grid(k) for k in SIGMA if k in data}
        return cls(np.arange(n) * dt, grid("voltage"), force, measured,
                   grid("p_acc") if "p_acc" in data else None,
                   grid("current") if "current" in data else None,
                   _sampled_every(raw, dt) if _holds_samples(data) else 1)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def lacking(self) -> dict[str, int]:
        """Ticks without a state, ticks without a command, and samples lost to a dropout."""
        state = np.isfinite(self.measured["position"])
        lost = sum(int(np.count_nonzero(state & ~np.isfinite(v))) for v in self.measured.values())
        return {"state": int(np.count_nonzero(~state)),
                "command": int(np.count_nonzero(state & ~np.isfinite(self.voltage))),
                "dropout": lost}


def _sampled_every(data: dict, dt: float) -> int:
    """Ticks between the load's samples: the median interval between their stamps (each row's
    stamp less the age of the sample it holds, force_age_ns; -1: none), so a lost sample now
    and then, a late start or samples off the tick grid are no other rate."""
    if "force_age_ns" not in data:
        return 1
    age = np.asarray(data["force_age_ns"], dtype=np.int64)
    t_ns = np.asarray(data["t_ns"], dtype=np.int64) if "t_ns" in data else \
        np.round(np.asarray(data["t"], dtype=float) * 1e9).astype(np.int64)
    stamps = np.unique((t_ns - age)[age >= 0])
    if len(stamps) < 2:
        return 1
    return max(1, int(round(float(np.median(np.diff(stamps))) * 1e-9 / dt)))


def _holds_samples(data: dict) -> bool:
    """Whether more than 1 % of the rows hold a sample of the load, not the force the plant
    said it applied (/eha/applied_input, which leaves out the last row)."""
    age = np.asarray(data.get("force_age_ns", [-1]))
    return np.count_nonzero(age >= 0) > 0.01 * len(age)


def _applied(data: dict) -> dict:
    """The inputs the plant applied (applied_voltage, applied_force), where the record has
    them, instead of the commands and the load's samples (which a real-time plant's ticks
    need not have taken as stamped)."""
    if "applied_voltage" not in data:
        return data
    u, f = (np.asarray(data[k], dtype=float) for k in ("applied_voltage", "applied_force"))
    have = np.isfinite(u) & np.isfinite(f)
    n = len(u)
    out = dict(data)
    out["voltage"] = np.where(have, u, data.get("voltage", np.full(n, np.nan)))
    out["force"] = np.where(have, f, data.get("force", np.zeros(n)))
    out["force_age_ns"] = np.where(have, -1, data.get("force_age_ns", np.full(n, -1, np.int64)))
    return out


def _ticks(stamps_ns) -> tuple[np.ndarray, float]:
    """(the tick of each stamp counted from the first, -1 for one left out; the tick period in
    s), as `ticks.place_holes` places them; FitError for jitter, saying where and how large (a
    hole in the ticks is no error: the fit leaves those ticks out)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if len(stamps) < 2:
        return np.arange(len(stamps)), 1.0
    try:
        period = tick_period(stamps)
        ticks = place_holes(stamps, anchor(stamps, period), period, "a state's stamp")
    except GridError as exc:
        raise FitError(f"the record's ticks: {exc}") from None
    kept = ticks[ticks >= 0]
    if np.any(np.diff(kept) < 1):
        raise FitError("the record's ticks: states out of order")
    return ticks, period * 1e-9


@dataclass(frozen=True)
class Estimate:
    key: str
    start: float
    value: float
    low: float  # 95 % interval
    high: float
    identifiable: bool
    note: str = ""


@dataclass
class FitResult:
    estimates: list[Estimate]
    correlation: np.ndarray
    rms_before: dict[str, float]  # signal -> residual RMS with the start values
    rms_after: dict[str, float]
    params: EhaParams  # the start parameters with the estimates
    warnings: list[str] = field(default_factory=list)
    evaluations: int = 0


def free_bounds(start: EhaParams, free: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the free keys from their rules, as ratios to their start values."""
    rules = {f.name: f.metadata["rule"] for f in fields(EhaParams)}
    low, high = [], []
    for key in free:
        rule = rules.get(key)
        if rule is None:
            raise FitError(f"--free {key}: not a plant parameter; allowed: "
                           f"{sorted(k for k, r in rules.items() if _numeric(r))}")
        if not _numeric(rule):
            raise FitError(f"--free {key}: its rule is {rule!r}, not a number to fit")
        value = getattr(start, key)
        if not value > 0:
            raise FitError(f"--free {key}: its start value is {value!r}; a fit scales each "
                           "parameter by its start, so give a positive one (--params)")
        if rule.startswith("range:"):
            lo, hi = (float(x) for x in rule.split(":")[1:])
        else:
            lo, hi = _RULE_BOUNDS[rule]
        # inside the rule: a positive value stays off 0
        low.append(max(lo / value, 1e-6))
        high.append(hi / value)
    return np.array(low), np.array(high)


def _numeric(rule: str) -> bool:
    return rule in _RULE_BOUNDS or rule.startswith("range:")


# The states each segment starts from that the fit estimates with the parameters (nuisance
# unknowns of multiple shooting): the slow states whose error a segment would carry to its
# end. Each is an offset from its measurement (the motor speed: smoothed; the current: from
# eq. 1) in units of how far that start can be off, and that is also its prior: a residual of
# its own, so an offset cannot wander off to make up for a wrong parameter. The position
# starts from its sample as it is: a smoothed one is off by tens of um where the piston sticks
# and slips within the smoothing window.
# (state, unit: m, rad/s, A)
SHOOTING = ((StateIndex.POSITION, 1e-6), (StateIndex.SPEED, 0.3), (StateIndex.CURRENT, 1.0))
# The piston's start velocity is one too: measured, in units of its noise scale (a 2-sigma
# draw taken as exact can start a stuck piston slipping); else from the smoothed position's
# rate, in units of DERIVED_VELOCITY (m/s, how far that rate is off in a transient).
DERIVED_VELOCITY = 1e-3
_SHOOTING_STEP = 0.01  # forward-difference step of the offsets, in their units


class Replay:
    """The record's inputs replayed through the plant in segments started from its states.

    The unknowns z are the free parameters as ratios to their start values, then per segment
    the offsets of its shooting states (SHOOTING and the velocity) from the measured start."""

    def __init__(self, record: Record, start: EhaParams, free: list[str], segment: float,
                 settle: float, sigma: dict[str, float] | None = None) -> None:
        self.record, self.start, self.free = record, start, free
        self.skip = max(1, round(settle / record.dt))  # ticks of each segment not compared
        scales = {**SIGMA, **(sigma or {})}
        self.signals = {k: scales[k] for k in record.measured}
        self.smooth = _smoothed(record, self.signals)
        self.segments = _segments(record, self.smooth["quiet"], max(1, round(segment / record.dt)),
                                  self.skip)
        self.valid = {k: np.isfinite(v) for k, v in record.measured.items()}
        velocity = self.signals.get("velocity", DERIVED_VELOCITY)
        self.shooting = SHOOTING[:1] + ((StateIndex.VELOCITY, velocity),) + SHOOTING[1:]
        if "motor_speed" not in self.signals:  # from the flow balance: off as the velocity is
            speed = max(SHOOTING[1][1], velocity * start.piston_area / start.pump_displacement)
            self.shooting = tuple((s, speed if s == StateIndex.SPEED else u) for s, u in self.shooting)
        if "p1" not in self.signals or "p2" not in self.signals:  # from a force balance
            stuck = start.static_friction / start.piston_area  # how far it can be off
            self.shooting += tuple((state, stuck) for state, signal in _MEASURED_STARTS
                                   if signal not in self.signals)
        self.excluded: list[int] = []  # segments no longer compared (see `exclude`)
        self.compared = np.zeros(len(record.t), dtype=bool)  # after each segment's settling
        self.segment_of = np.full(len(record.t), -1)  # the segment that writes each tick
        for i, (a, b) in enumerate(self.segments):
            self.compared[a + self.skip:b + 1] = True
            self.segment_of[a + 1:b + 1] = i
        self.evaluations = 0

    def rows(self, only: int | None = None) -> dict[str, np.ndarray]:
        """The ticks each signal is compared at (of segment `only`): after each segment's
        settling, where it was measured."""
        mask = self.compared if only is None else self.compared & (self.segment_of == only)
        return {k: np.nonzero(mask & self.valid[k])[0] for k in self.signals}

    @property
    def n_unknowns(self) -> int:
        return len(self.free) + len(self.shooting) * len(self.segments)

    def params(self, z: np.ndarray) -> EhaParams:
        return self.start.with_(**{k: float(getattr(self.start, k) * r)
                                   for k, r in zip(self.free, z[:len(self.free)], strict=True)})

    def simulate(self, params: EhaParams, z: np.ndarray | None = None,
                 only: int | None = None, shift: np.ndarray | None = None
                 ) -> dict[str, np.ndarray]:
        """The plant's signals at the compared ticks of every segment (of segment `only`), NaN
        where it failed; `shift` is added to every segment's start state."""
        rec = self.record
        offsets = self.offsets(z)
        out = {k: np.full(len(rec.t), np.nan) for k in self.signals}
        for i, ((a, b), offset) in enumerate(zip(self.segments, offsets, strict=True)):
            if only is not None and i != only:
                continue
            y0 = self.initial_state(params, a) + (0.0 if shift is None else shift)
            for (state, unit), d in zip(self.shooting, offset, strict=True):
                y0[state] += d * unit
            try:
                states = EhaPlant(params, y0).replay(rec.dt, rec.voltage[a:b], rec.force[a:b])
            except (IntegrationError, ValueError):
                continue  # this segment stays NaN: a large residual
            for name in self.signals:
                out[name][a + self.skip:b + 1] = states[self.skip - 1:, _STATE[name]]
        self.evaluations += 1
        return out

    def offsets(self, z: np.ndarray | None) -> np.ndarray:
        """The segments' offsets (rows) in z."""
        if z is None:
            return np.zeros((len(self.segments), len(self.shooting)))
        return z[len(self.free):].reshape(len(self.segments), len(self.shooting))

    def initial_state(self, params: EhaParams, k: int) -> np.ndarray:
        """The measured state at tick k; what is not measured from the plant's own balance."""
        rec, m, smooth = self.record, self.record.measured, self.smooth
        y = np.zeros(N_STATES)
        y[StateIndex.POSITION] = m["position"][k]
        y[StateIndex.VELOCITY] = m["velocity"][k] if "velocity" in m else smooth["position_rate"][k]
        if "p1" not in m or "p2" not in m:
            y[StateIndex.P1], y[StateIndex.P2] = self.balanced_pressures(params, k, y)
        if "p1" in m:
            y[StateIndex.P1] = m["p1"][k]
        if "p2" in m:
            y[StateIndex.P2] = m["p2"][k]
        y[StateIndex.SPEED] = smooth["motor_speed"][k] if "motor_speed" in m else \
            self.pumped_speed(params, k, y)
        if rec.p_acc is not None and params.refeeding and np.isfinite(rec.p_acc[k]):
            ratio = params.accumulator_initial_pressure / max(rec.p_acc[k], 1.0)
            y[StateIndex.ACC_OIL] = params.accumulator_initial_gas_volume * (
                1.0 - ratio ** (1.0 / params.polytropic_exponent))
        if rec.current is not None and np.isfinite(rec.current[k]):
            y[StateIndex.CURRENT] = rec.current[k]
        elif "motor_speed" in m:
            y[StateIndex.CURRENT] = self.observed_current(params, k)
        else:  # the torque balance at that speed
            y[StateIndex.CURRENT] = (params.motor_viscous_friction * y[StateIndex.SPEED]
                                     + params.pump_displacement * (y[StateIndex.P1] - y[StateIndex.P2])
                                     ) / params.torque_constant
        return y

    def pumped_speed(self, params: EhaParams, k: int, y: np.ndarray) -> float:
        """Where no motor speed is measured: the speed at which the pump delivers the jack's
        flow A v and the leakages at the start's pressures (eqs. 2 and 6 at steady state)."""
        dp = y[StateIndex.P1] - y[StateIndex.P2]
        flow = (params.piston_area * y[StateIndex.VELOCITY]
                + (params.pump_internal_leakage + params.jack_internal_leakage) * dp
                + params.pump_external_leakage * (y[StateIndex.P1] - self.accumulator_pressure(params, k)))
        return flow / params.pump_displacement

    def balanced_pressures(self, params: EhaParams, k: int, y: np.ndarray) -> tuple[float, float]:
        """The chambers' pressures at tick k from the piston's force balance (eq. 8): the
        pressure difference that accelerates the piston as the smoothed position does against
        the load and the sliding friction (none where it sticks: there it is anywhere within
        the static friction, which the offsets' prior says), the low side at the
        accumulator's pressure (the refeeding circuit holds it there)."""
        p = pack(params)[0]
        v, x = y[StateIndex.VELOCITY], y[StateIndex.POSITION]
        held = (params.moving_mass * self.smooth["position_accel"][k] + self.record.force[k]
                - end_stop_force(x, v, p) + friction_force(v, 0.0, p)) / params.piston_area
        low = self.accumulator_pressure(params, k)
        return (low + max(held, 0.0), low + max(-held, 0.0))

    def accumulator_pressure(self, params: EhaParams, k: int) -> float:
        """The accumulator's pressure at tick k: recorded, else its precharge."""
        p_acc = self.record.p_acc[k] if self.record.p_acc is not None else math.nan
        return p_acc if math.isfinite(p_acc) else params.accumulator_initial_pressure

    def observed_current(self, params: EhaParams, k: int) -> float:
        """The winding current at tick k from the electrical half of eq. (1), L di/dt =
        U - K_c omega - R i, driven by the recorded voltage (through the current protection)
        and the measured speed over the OBSERVER_S before it: a first-order lag of L/R that
        forgets where it started (from the torque balance)."""
        rec, speed, m = self.record, self.smooth["motor_speed"], self.record.measured
        p = pack(params)[0]
        first = max(0, k - round(OBSERVER_S / rec.dt))
        unknown = np.nonzero(~np.isfinite(rec.voltage[first:k]))[0]
        first += int(unknown[-1]) + 1 if len(unknown) else 0  # from the last unknown input on
        load = m["p1"][first] - m["p2"][first] if "p1" in m and "p2" in m else 0.0
        load = load if np.isfinite(load) else 0.0
        i = (params.motor_viscous_friction * speed[first] + params.pump_displacement * load
             ) / params.torque_constant
        decay = math.exp(-rec.dt * params.winding_resistance / params.winding_inductance)
        for j in range(first, k):
            omega = 0.5 * (speed[j] + speed[j + 1])
            u = protected_voltage(rec.voltage[j], omega, p)
            steady = (u - params.back_emf_constant * omega) / params.winding_resistance
            i = steady + (i - steady) * decay
        return i

    def residuals(self, z: np.ndarray, only: int | None = None,
                  shift: np.ndarray | None = None) -> np.ndarray:
        """Weighted residuals of all compared ticks (of segment `only`), then the priors."""
        try:
            sim = self.simulate(self.params(z), z, only, shift)
        except ParameterError:
            sim = {k: np.full(len(self.record.t), np.nan) for k in self.signals}
        rows = self.rows(only)
        r = np.concatenate([((sim[k] - self.record.measured[k]) / sigma)[rows[k]]
                            for k, sigma in self.signals.items()])
        prior = self.offsets(z) if only is None else self.offsets(z)[only]
        return np.concatenate([np.where(np.isfinite(r), r, 1e6), prior.ravel()])

    def exclude(self, segments: list[int]) -> None:
        """Compare no tick of these segments any more."""
        for i in segments:
            a, b = self.segments[i]
            self.compared[a + 1:b + 1] = False
            self.excluded.append(i)

    def misfits(self, z: np.ndarray) -> np.ndarray:
        """The RMS of each segment's weighted residuals (in noise scales; NaN if excluded)."""
        out = np.full(len(self.segments), np.nan)
        for i in range(len(self.segments)):
            if i not in self.excluded:
                r = self.residuals(z, only=i)[:-len(self.shooting)]
                out[i] = float(np.sqrt(np.mean(r ** 2))) if len(r) else np.nan
        return out

    def cliffs(self, z: np.ndarray, base: np.ndarray, steps: np.ndarray) -> dict[int, str]:
        """The segments (compared) whose derivative in a free parameter, forward against
        backward over its relative step from z (its residuals `base`), differs by more than
        CLIFF of its size: the step flips a slip there. Segment -> the first such parameter."""
        seg = self.clusters()
        out: dict[int, str] = {}
        for j, key in enumerate(self.free):
            dz = np.zeros_like(z)
            dz[j] = steps[j] * max(abs(z[j]), 1.0)
            ahead, behind = self.residuals(z + dz) - base, base - self.residuals(z - dz)
            for i in cliff_segments(ahead, behind, seg, len(self.segments)):
                if i not in self.excluded:
                    out.setdefault(int(i), key)
        return out

    def measured_start_residuals(self, ratios: np.ndarray) -> np.ndarray:
        """The residuals of the record for parameter ratios alone, every segment started at
        its measured state (no offsets, no priors)."""
        shooting = self.n_unknowns - len(self.free)
        return self.residuals(np.concatenate([ratios, np.zeros(shooting)]))[:-shooting]

    def fit_offsets(self, z: np.ndarray) -> np.ndarray:
        """z with each segment's offsets fitted alone, the parameters held (small problems)."""
        z = z.copy()
        width = len(self.shooting)
        for i in range(len(self.segments)):
            at = len(self.free) + i * width

            def one(d, i=i, at=at):
                z[at:at + width] = d
                return self.residuals(z, only=i)

            z[at:at + width] = least_squares(one, z[at:at + width], diff_step=_SHOOTING_STEP,
                                             x_scale=1.0, xtol=1e-8, ftol=1e-8).x
        return z

    def sparsity(self):
        """Which unknowns each residual depends on: every parameter, and its own segment's
        offsets (so the forward differences perturb all segments' offsets at once)."""
        rows = np.concatenate([self.segment_of[at] for at in self.rows().values()])
        shooting = self.n_unknowns - len(self.free)
        pattern = lil_matrix((len(rows) + shooting, self.n_unknowns), dtype=np.int8)
        pattern[:len(rows), :len(self.free)] = 1
        for j in range(len(self.shooting)):
            pattern[np.arange(len(rows)), len(self.free) + rows * len(self.shooting) + j] = 1
        pattern[len(rows) + np.arange(shooting), len(self.free) + np.arange(shooting)] = 1
        return pattern

    def start_noise(self, z: np.ndarray) -> list[np.ndarray]:
        """For each start state taken as measured (not an offset), the change of the residuals
        when every segment starts one noise scale off in it, per segment (rows: residuals,
        columns: segments): how the measurement noise of the starts moves the estimate."""
        base = self.residuals(z)
        seg = self.clusters()
        out = []
        for state, signal in _MEASURED_STARTS:
            if signal not in self.signals:
                continue
            shift = np.zeros(N_STATES)
            shift[state] = 0.1 * self.signals[signal]
            change = (self.residuals(z, shift=shift) - base) / 0.1
            cols = np.zeros((len(base), len(self.segments)))
            cols[np.arange(len(base)), seg] = change
            out.append(cols)
        return out

    def clusters(self) -> np.ndarray:
        """Per residual row: the segment it belongs to (a prior row: its offset's segment)."""
        shooting = np.repeat(np.arange(len(self.segments)), len(self.shooting))
        return np.concatenate([*(self.segment_of[at] for at in self.rows().values()), shooting])

    def rms(self, params: EhaParams, z: np.ndarray | None = None) -> dict[str, float]:
        sim = self.simulate(params, z)
        return {k: float(np.sqrt(np.nanmean((sim[k] - self.record.measured[k])[at] ** 2)))
                for k, at in self.rows().items()}


def cliff_segments(ahead: np.ndarray, behind: np.ndarray, segment: np.ndarray,
                   n: int) -> np.ndarray:
    """The segments (of n; `segment` of each row) where the residuals' change over a step
    ahead and over the same step behind differ by more than CLIFF of their mean change, or of
    the median segment's where that is larger (a smooth misfit gives the two equal to the
    step's size, relatively; a cliff, a jump on one side; a segment the parameter hardly moves
    has only the integrator's noise in both)."""
    diff = np.bincount(segment, (ahead - behind) ** 2, n)
    mean = np.bincount(segment, (0.5 * (ahead + behind)) ** 2, n)
    return np.nonzero(diff > CLIFF ** 2 * np.maximum(mean, np.median(mean)))[0]


def _segments(record: Record, quiet: np.ndarray, length: int, skip: int
              ) -> list[tuple[int, int]]:
    """(first, last tick) of each segment: each started at a quiet tick (`_smoothed`) with
    every signal measured, through ticks whose inputs are known (a tick without a command ends
    one: what the plant got over it is unknown), of `length` ticks and on to the next quiet
    tick (twice `length` at most); one with nothing to compare after `skip` ticks is left
    out."""
    n = len(record.t) - 1  # ticks to step
    known = np.isfinite(record.voltage) & np.isfinite(record.force)
    start = known & quiet & np.logical_and.reduce([np.isfinite(v) for v in record.measured.values()])
    out, k = [], 0
    while k < n:
        if not start[k]:
            k += 1
            continue
        stop = min(k + length, n)
        while stop < min(k + 2 * length, n) and not start[stop]:
            stop += 1
        unknown = np.nonzero(~known[k:stop])[0]
        b = k + int(unknown[0]) if len(unknown) else stop
        if b - k > skip:
            out.append((k, b))
        k = b
    return out


def _smoothed(record: Record, scales: dict[str, float]) -> dict[str, np.ndarray]:
    """The motor speed the segments start from, smoothed (a local quadratic over SMOOTH_S,
    Savitzky-Golay; as it is in a record shorter than that), the position's rate (the start
    velocity where it is not measured), and the ticks a segment may start at (`quiet`): the
    noise of a start speed is carried through the whole segment (0.5 rad/s of motor speed is
    0.1 mm/s of piston speed). Within a transient (a load step) no quadratic follows the
    position and its rate is far off (0.2-0.4 m/s after a 10 kN step): where the velocity is
    not measured, a tick whose position the smoothing misses by more than QUIET times its
    median or the noise scale (an RMS over the window) is no start. A tick a signal lacks is
    interpolated from its neighbours for the smoothing."""
    window = max(5, 2 * round(SMOOTH_S / record.dt / 2) + 1)
    m = {k: _filled(v) for k, v in record.measured.items()}
    smooth = len(record.t) > window
    out = {name: savgol_filter(m[name], window, 2) if smooth else m[name]
           for name in ("motor_speed",) if name in m}
    out["position_rate"] = (savgol_filter(m["position"], window, 2, deriv=1, delta=record.dt)
                            if smooth else np.gradient(m["position"], record.dt))
    out["position_accel"] = (savgol_filter(m["position"], window, 2, deriv=2, delta=record.dt)
                             if smooth else np.zeros(len(record.t)))
    out["quiet"] = np.ones(len(record.t), dtype=bool)
    if smooth and "velocity" not in m:
        missed = (m["position"] - savgol_filter(m["position"], window, 2)) ** 2
        local = np.sqrt(np.convolve(missed, np.ones(window) / window, mode="same"))
        out["quiet"] = local <= QUIET * max(float(np.median(local)), scales["position"])
    return out


def _filled(v: np.ndarray) -> np.ndarray:
    """v with its NaN (ticks it lacks) interpolated from its neighbours, for the smoothing."""
    ok = np.isfinite(v)
    if ok.all() or not ok.any():
        return v
    at = np.arange(len(v))
    return np.interp(at, at[ok], v[ok])


# The start states taken from the measurement as they are (their noise is propagated into the
# intervals, `Replay.start_noise`), with the signal that measures each.
_MEASURED_STARTS = ((StateIndex.P1, "p1"), (StateIndex.P2, "p2"))
_STATE = {"position": StateIndex.POSITION, "velocity": StateIndex.VELOCITY, "p1": StateIndex.P1,
          "p2": StateIndex.P2, "motor_speed": StateIndex.SPEED}


def excitation(t: float) -> float:
    """A setpoint (m) that makes a record a fit can use: steps of +/-3 mm every 0.5 s on a
    4 mm sine at 0.8 Hz, slow and fast strokes both ways (a sine alone moves at too few speeds
    to tell the viscous from the Coulomb friction)."""
    return 0.004 * math.sin(2 * math.pi * 0.8 * t) + (0.003 if t % 1.0 < 0.5 else -0.003)


def synthetic_record(truth: EhaParams, setpoint, load, duration: float,
                     noise: dict[str, float], seed: int = 0, dt: float = 1e-3) -> Record:
    """A record of the virtual actuator `truth` in closed loop (the default PID on `setpoint`,
    `load` on the piston; both functions of t), its signals measured with white noise of the
    given standard deviations (seeded): a fit's known answer, or a check before a test on a
    real actuator that its excitation can tell the parameters apart."""
    from eha_controller import PositionController
    from eha_sim.experiments.closed_loop import run_closed_loop
    from eha_sim.experiments.scenarios import controller_config

    tr = run_closed_loop(EhaPlant(truth), PositionController(controller_config({})), setpoint,
                         load, duration, dt)
    rng = np.random.default_rng(seed)
    data = {k: tr[k] for k in ("t", "voltage", "force", "p_acc")}
    data.update({k: tr[k] + rng.normal(0.0, s, len(tr[k])) for k, s in noise.items()})
    return Record.from_columns(data)


def fit(record: Record, start: EhaParams, free: list[str], segment: float = 0.2,
        settle: float = 0.01, sigma: dict[str, float] | None = None) -> FitResult:
    """Estimate the `free` plant parameters from `record`, starting from `start`.

    Two passes. A scout: the parameters alone on segments of SCOUT_S from the measured states,
    with a robust loss: short segments barely drift, so the misfit is smooth in the parameters
    far from the optimum (long segments with their own start states, from far, end in
    basins of their own: a slip too early or too late). Then the estimate: segments of
    `segment` s whose start offsets are fitted, each segment's alone first, then everything
    by plain least squares, from which the intervals come."""
    if not free:
        raise FitError("--free: name at least one plant parameter to fit")
    if len(set(free)) != len(free):
        raise FitError(f"--free {','.join(free)}: a key is named twice")
    low, high = free_bounds(start, free)
    x0 = np.clip(np.ones(len(free)), low * (1 + 1e-9), high * (1 - 1e-9))
    replay = Replay(record, start, free, segment, settle, sigma)
    warnings = left_out(replay)
    scout = Replay(record, start, free, min(SCOUT_S, segment), min(settle, SCOUT_SETTLE_S), sigma)
    rough = least_squares(scout.measured_start_residuals, x0, bounds=(low, high),
                          diff_step=1e-3, x_scale=1.0, loss="soft_l1", f_scale=ROBUST_SCALE,
                          xtol=1e-6, ftol=1e-6)
    shooting = replay.n_unknowns - len(free)
    bounds = (np.concatenate([low, np.full(shooting, -np.inf)]),
              np.concatenate([high, np.full(shooting, np.inf)]))
    steps = np.concatenate([np.full(len(free), 1e-3), np.full(shooting, _SHOOTING_STEP)])
    z = replay.fit_offsets(np.concatenate([rough.x, np.zeros(shooting)]))

    def solve(z):
        return least_squares(replay.residuals, z, bounds=bounds, jac_sparsity=replay.sparsity(),
                             diff_step=steps, x_scale=1.0, xtol=1e-8, ftol=1e-8,
                             max_nfev=JOINT_NFEV)

    sol = solve(z)
    for _ in range(2):
        # A segment through a stick-slip event the model reproduces only at the exact values
        # (the piston sticks or slips on a hair's breadth) is a cliff in the misfit: judged at
        # the joint optimum (not at the scout's: there a segment can be far off that fits at
        # the optimum), it is left out, said, and the rest solved again.
        # A segment whose derivative in a parameter jumps with the sign of the step (a slip
        # that one side of the step flips) gives a Jacobian not to be trusted: left out too.
        misfit = replay.misfits(sol.x)
        why = {i: f"its misfit is {m:.1f} noise scales (a stick-slip event?)"
               for i, m in enumerate(misfit) if m > OUTLIER * np.nanmedian(misfit)}
        for i, key in replay.cliffs(sol.x, sol.fun, steps[:len(free)]).items():
            why.setdefault(i, f"its derivative in {key} jumps with the sign of the step (a "
                              "slip the step flips: a stick-slip cliff)")
        if not why:
            break
        if len(replay.excluded) + len(why) > MAX_EXCLUDED * len(replay.segments):
            warnings.append(f"{len(why)} more segments are outliers or cliffs; more than "
                            f"{MAX_EXCLUDED:.0%} of them cannot be left out: the estimates may "
                            "carry their bias")
            break
        replay.exclude(sorted(why))
        warnings += [f"segment {replay.record.t[replay.segments[i][0]]:.3f}-"
                     f"{replay.record.t[replay.segments[i][1]]:.3f} s left out: {why[i]}"
                     for i in sorted(why)]
        sol = solve(sol.x)
    fitted = replay.params(sol.x)
    estimates, corr, noted = _intervals(sol, start, free, replay.clusters(),
                                        replay.start_noise(sol.x))
    warnings += noted
    return FitResult(estimates, corr, replay.rms(start), replay.rms(fitted, sol.x), fitted,
                     warnings, scout.evaluations + replay.evaluations)


def left_out(replay: Replay) -> list[str]:
    """What of the record the fit leaves out or sees late, as warnings (none if nothing);
    FitError if fewer than MIN_SEGMENTS segments remain."""
    rec, lack = replay.record, replay.record.lacking()
    if len(replay.segments) < MIN_SEGMENTS:
        raise FitError(f"too little of the record remains to fit: {len(replay.segments)} "
                       f"segment(s) of its {len(rec.t)} ticks ({lack['state']} ticks without a "
                       f"state, {lack['command']} without a command, {lack['dropout']} samples "
                       f"of a sensor dropout); a fit needs {MIN_SEGMENTS}, each with more than "
                       f"the {replay.skip} ticks of settling")
    out = []
    if (every := rec.force_every) > 1:
        out.append(f"the external force is sampled every {every} ticks "
                   f"({1 / (every * rec.dt):.0f} Hz) and held between: a change of the load is "
                   f"seen up to {(every - 1) * rec.dt * 1e3:.0f} ms late, which the estimates "
                   "carry where the load moves; record it at the tick rate")
    if not any(lack.values()):
        return out
    share = 1.0 - np.count_nonzero(replay.segment_of >= 0) / max(len(rec.t) - 1, 1)
    return [*out, f"left out: {lack['state']} ticks without a recorded state (a gap, or stamped off "
            f"its tick), {lack['command']} without a command (segments end there: the input "
            f"over them is unknown), {lack['dropout']} samples of a sensor dropout; "
            f"{share:.1%} of the ticks in no segment"]


def _intervals(sol, start: EhaParams, free: list[str], clusters: np.ndarray,
               start_noise: list[np.ndarray]):
    """95 % intervals, correlations and warnings of the parameters at the optimum.

    The covariance is the cluster-robust sandwich H^-1 Omega H^-1 of all unknowns (Liang and
    Zeger, Biometrika 73, 1986), H = J'J, Omega the sum over segments of the outer products of
    their summed scores J'r: the residuals of one segment share its start (the start's noise
    rings through the chambers, a wrong start speed drifts the whole segment), and counting
    them as independent made the intervals several times too narrow. The segments' offsets are
    unknowns too, so they widen the parameters' intervals as they should; Student's t with
    one degree of freedom fewer than the segments."""
    jac = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
    m, n_all = jac.shape
    n = len(free)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tiny = sv <= sv.max() * 1e-9 if sv.max() > 0 else np.ones(len(sv), dtype=bool)
    h_inv = (vt.T * np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)) @ vt
    ids, which = np.unique(clusters, return_inverse=True)
    summed = np.zeros((len(ids), n_all))
    np.add.at(summed, which, jac * sol.fun[:, None])
    c = len(ids)
    correction = c / max(c - 1, 1) * (m - 1) / max(m - n_all, 1)
    omega = summed.T @ summed * correction
    for change in start_noise:  # the starts' own noise, one noise scale each, segment by segment
        moved = jac.T @ change
        omega += moved @ moved.T
    cov = (h_inv @ omega @ h_inv)[:n, :n]
    dof = max(c - 1, 1)
    unseen = np.abs(vt[tiny][:, :n]).max(axis=0) > 1e-3 if tiny.any() else np.zeros(n, bool)
    sd = np.where(unseen, np.inf, np.sqrt(np.maximum(np.diag(cov), 0.0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, np.nan)
    np.fill_diagonal(corr, 1.0)
    q = float(student_t.ppf(0.975, dof))
    estimates, warnings = [], []
    for j, key in enumerate(free):
        scale = getattr(start, key)
        value = float(sol.x[j] * scale)
        half = float(q * sd[j] * scale)
        note = ""
        if not math.isfinite(half):
            note = "not identifiable: the record does not depend on it"
        elif half > abs(value):
            note = f"not identifiable: its 95 % interval (+/-{half:.3g}) is wider than its value"
        others = [free[i] for i in range(len(free)) if i != j and abs(corr[j, i]) > CORRELATED]
        if others and not note:
            note = f"not separable from {', '.join(others)} (|correlation| > {CORRELATED})"
        if note:
            warnings.append(f"{key}: {note}")
        estimates.append(Estimate(key, float(scale), value, value - half, value + half,
                                  not note, note))
    return estimates, corr, warnings
