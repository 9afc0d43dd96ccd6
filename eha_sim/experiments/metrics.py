"""The measures of each scenario kind (rise time, error under load, pressures, stick-slip,
tracking error) and the paper's claims checked on them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from eha_sim.errors import ScenarioError
from eha_sim.experiments.closed_loop import Trajectory
from eha_sim.experiments.scenarios import Run, Scenario, run_faults, run_run
from eha_sim.model.faults import Fault
from eha_sim.model.params import load_params


def _last_exit(t: np.ndarray, outside: np.ndarray, t0: float) -> float:
    """Time after t0 from which `outside` stays False (inf if it never settles)."""
    idx = np.nonzero(outside)[0]
    if len(idx) == 0:
        return 0.0
    if idx[-1] == len(t) - 1:
        return float("inf")
    return float(t[idx[-1] + 1] - t0)


def step_load_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    t, x, sp = tr["t"], tr["position"], tr["setpoint"]
    step, t_load = s.setpoint.value, s.load.start
    band = s.metrics["settle_band"] * abs(step)
    pre = t < t_load
    reached = x >= 0.9 * step
    rise = t[np.argmax(reached)] - t[np.argmax(x >= 0.1 * step)] if reached.any() else float("inf")
    post = ~pre
    err = x - sp
    return {
        "rise_time_s": float(rise),
        "overshoot_pct": float(max(0.0, (x[pre].max() - step) / step * 100)),
        "settling_time_s": _last_exit(t[pre], np.abs(err[pre]) > band, s.setpoint.start),
        "load_deviation_m": float(np.abs(err[post]).max()),
        "load_recovery_s": _last_exit(t[post], np.abs(err[post]) > band, t_load),
        "final_error_m": float(abs(err[-1])),
        "settle_band_m": band,
        # integral of time x absolute error (m s^2), the classic tuning objective
        "itae": float(np.sum(t[:-1] * np.abs(err[:-1]) * np.diff(t))),
    }


def pressure_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    t0, t1 = s.metrics["ripple_window"]
    after = tr["t"] >= s.metrics["load_time"]
    load_p = tr["p1"] - tr["p2"]
    return {
        "ripple_pa": float(np.ptp(load_p[tr.window(t0, t1)])),
        "min_p1_pa": float(tr["p1"][after].min()),
        "min_p2_pa": float(tr["p2"][after].min()),
        "max_p1_pa": float(tr["p1"][after].max()),
        "p_acc_pa": float(tr["p_acc"][0]),
    }


def low_velocity_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    v_ramp = s.metrics["ramp_speed"]
    settled = tr["t"] >= s.duration / 4  # past the start-up transient
    v = tr["velocity"][settled]
    return {
        "mean_velocity_mps": float(v.mean()),
        "peak_velocity_mps": float(np.abs(v).max()),
        "velocity_std_mps": float(v.std()),
        "slip_events": slips(v, 10 * v_ramp),
        "stick_fraction": float(np.mean(np.abs(v) < 0.1 * v_ramp)),
    }


def tracking_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    e = tr["setpoint"] - tr["position"]
    return {"rms_error_m": float(np.sqrt(np.mean(e**2))), "max_error_m": float(np.abs(e).max())}


def fault_of(s: Scenario) -> Fault:
    """The fault a fault scenario injects (in its one faulty run)."""
    (fault,), = (f for f in (run_faults(s, r) for r in s.runs) if f)
    return fault


def fault_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    """What a fault does to the step-and-load run: the position error, and the motor speed
    and load pressure while the load is held (the mean over `hold_window`)."""
    hold = tr.window(*s.metrics["hold_window"])
    after = tr["t"] >= fault_of(s).start
    error = np.abs(tr["position"] - tr["setpoint"])
    return {"max_error_after_fault_m": float(error[after].max()),
            "hold_error_m": float(error[hold].max()),
            "hold_motor_speed_rad_s": float(tr["motor_speed"][hold].mean()),
            "hold_dp_pa": float((tr["p1"] - tr["p2"])[hold].mean())}


def slips(v: np.ndarray, speed: float) -> int:
    """Slips in a velocity signal: the times |v| rises above `speed` (m/s) from below it."""
    fast = np.abs(v) > speed
    return int(np.count_nonzero(fast[1:] & ~fast[:-1]))


def holding(tr: Trajectory, load_start: float, settle_time: float, last_from: float,
            slip_speed: float) -> dict[str, float]:
    """Whether a loop holding its setpoint under a load rests or hunts: the deviation the load
    causes from `load_start` on, the position's peak-to-peak from `settle_time` on, and from
    `last_from` on the slips (|v| up through `slip_speed`) and the peak velocity; the error at
    the end."""
    t, err, v = tr["t"], tr["position"] - tr["setpoint"], tr["velocity"]
    last = t >= last_from
    return {"load_deviation_m": float(np.abs(err[t >= load_start]).max()),
            "peak_to_peak_m": float(np.ptp(tr["position"][t >= settle_time])),
            "slips_last": slips(v[last], slip_speed),
            "peak_velocity_last_mps": float(np.abs(v[last]).max()),
            "final_error_m": float(abs(err[-1]))}


def hold_metrics(s: Scenario, tr: Trajectory) -> dict[str, float]:
    """Holding the setpoint under the load (`holding`), settings from the scenario's metrics:
    settle_time, last (the run's last seconds) and slip_speed."""
    m = s.metrics
    return holding(tr, s.load.start, m["settle_time"], s.duration - m["last"], m["slip_speed"])


MEASURES = {"step_load": step_load_metrics, "pressure": pressure_metrics,
            "low_velocity": low_velocity_metrics, "tracking": tracking_metrics,
            "fault": fault_metrics, "hold": hold_metrics}


def run_metrics(s: Scenario, run: Run, params_file=None) -> dict[str, float]:
    """The metrics of one run of a scenario, headless."""
    return {k: float(v) for k, v in MEASURES[s.kind](s, run_run(s, run, params_file)).items()}


def evaluate(s: Scenario, trajectories: dict[str, Trajectory]) -> dict[str, dict[str, float]]:
    """Metrics of each run, by run name."""
    return {name: MEASURES[s.kind](s, tr) for name, tr in trajectories.items()}


@dataclass(frozen=True)
class Claim:
    """A statement a scenario may check (`claims:` in its entry): on a scenario of `kind`,
    comparing the metrics of the named `runs`."""

    kind: str
    runs: tuple[str, ...]
    text: str
    check: Callable[[Scenario, dict[str, dict[str, float]]], bool]


def _extra_speed(s: Scenario, m: dict) -> float:
    """The motor speed (rad/s) the fault's extra leakage takes at the faulty run's load pressure."""
    fault = fault_of(s)
    kip = getattr(load_params(), fault.name)  # the healthy coefficient the fault multiplies
    return kip * (fault.size * m["leaking"]["hold_dp_pa"] - m["healthy"]["hold_dp_pa"]) \
        / load_params().pump_displacement


HOLD_REST = 10e-6  # m: peak-to-peak of a loop at rest (the slip of stiction is 43 um)

CLAIMS = {
    "settles_before_load": Claim(
        "step_load", ("nonlinear",), "the 10 mm step settles before the load is applied",
        lambda s, m: m["nonlinear"]["settling_time_s"] < s.load.start),
    "recovers_under_load": Claim(
        "step_load", ("nonlinear",), "the deviation under the 10 kN load recovers into the settle band",
        lambda s, m: m["nonlinear"]["load_recovery_s"] < s.duration - s.load.start),
    "refeeding_cuts_ripple": Claim(
        "pressure", ("with_refeeding", "linear"), "the refeeding circuit reduces the pressure ripple",
        lambda s, m: m["with_refeeding"]["ripple_pa"] < m["linear"]["ripple_pa"]),
    "refeeding_holds_low_side": Claim(
        "pressure", ("with_refeeding",), "with refeeding the low side stays near P_ac (>= 0.8 P_ac)",
        lambda s, m: m["with_refeeding"]["min_p2_pa"] >= 0.8 * m["with_refeeding"]["p_acc_pa"]),
    "linear_low_side_negative": Claim(
        "pressure", ("linear",), "the linear model's low side goes far below (< 0 Pa absolute)",
        lambda s, m: m["linear"]["min_p2_pa"] < 0.0),
    "stribeck_oscillates": Claim(
        "low_velocity", ("stribeck",),
        "Stribeck friction makes the velocity oscillate (peak > 10x ramp speed, >= 3 slips)",
        lambda s, m: m["stribeck"]["peak_velocity_mps"] > 10 * s.metrics["ramp_speed"]
        and m["stribeck"]["slip_events"] >= 3),
    "viscous_follows_ramp": Claim(
        "low_velocity", ("viscous_only",),
        "without Stribeck friction the ramp is followed smoothly (peak < 2x ramp speed)",
        lambda s, m: m["viscous_only"]["peak_velocity_mps"] < 2 * s.metrics["ramp_speed"]),
    "gain_variable_cuts_error": Claim(
        "tracking", ("fixed", "gain_variable"),
        "the gain-variable PID cuts the RMS tracking error by at least 30 %",
        lambda s, m: m["gain_variable"]["rms_error_m"] <= 0.7 * m["fixed"]["rms_error_m"]),
    "holds_without_hunting": Claim(
        "hold", ("fixed", "gain_variable"),
        f"both PIDs come to rest under the load: no slip at the end, under {HOLD_REST * 1e6:g} um "
        "peak-to-peak from settle_time on",
        lambda s, m: all(m[r]["slips_last"] == 0 and m[r]["peak_to_peak_m"] < HOLD_REST
                         for r in ("fixed", "gain_variable"))),
    "loop_hides_leakage": Claim(
        "fault", ("leaking",),
        "the position loop hides most of it: the piston stays within 3 % of the step",
        lambda s, m: m["leaking"]["max_error_after_fault_m"] < 0.03 * abs(s.setpoint.value)),
    "motor_makes_up_leakage": Claim(
        "fault", ("healthy", "leaking"),
        "the motor turns faster to hold the load, by the extra leakage over the displacement "
        "(within 10 %)",
        lambda s, m: abs(m["leaking"]["hold_motor_speed_rad_s"] - m["healthy"]["hold_motor_speed_rad_s"]
                         - _extra_speed(s, m)) < 0.1 * _extra_speed(s, m)),
}


def check_claims(s: Scenario) -> None:
    """ValueError naming a claim of the scenario that is not known, not of its kind, or
    compares a run it does not have."""
    runs = {r.name for r in s.runs}
    for name in s.claims:
        claim = CLAIMS.get(name)
        if claim is None:
            raise ScenarioError(f"scenario {s.name}: claims: {name!r} must be one of {sorted(CLAIMS)}")
        if claim.kind != s.kind:
            raise ScenarioError(f"scenario {s.name}: claim {name} is of kind {claim.kind}, "
                                f"the scenario of kind {s.kind}")
        if not set(claim.runs) <= runs:
            raise ScenarioError(f"scenario {s.name}: claim {name} compares the runs {list(claim.runs)}; "
                                f"the scenario has {sorted(runs)}")


def claims(s: Scenario, m: dict[str, dict[str, float]]) -> list[tuple[str, bool]]:
    """The statements the scenario names (`claims:`), each with whether the metrics bear it out."""
    return [(CLAIMS[name].text, bool(CLAIMS[name].check(s, m))) for name in s.claims]
