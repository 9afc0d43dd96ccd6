"""The measures of each scenario kind (rise time, error under load, pressures, stick-slip,
tracking error) and the paper's claims checked on them."""

from __future__ import annotations

import numpy as np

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
    fast = np.abs(v) > 10 * v_ramp
    return {
        "mean_velocity_mps": float(v.mean()),
        "peak_velocity_mps": float(np.abs(v).max()),
        "velocity_std_mps": float(v.std()),
        "slip_events": int(np.count_nonzero(fast[1:] & ~fast[:-1])),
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


MEASURES = {"step_load": step_load_metrics, "pressure": pressure_metrics,
            "low_velocity": low_velocity_metrics, "tracking": tracking_metrics,
            "fault": fault_metrics}


def run_metrics(s: Scenario, run: Run, params_file=None) -> dict[str, float]:
    """The metrics of one run of a scenario, headless."""
    return {k: float(v) for k, v in MEASURES[s.kind](s, run_run(s, run, params_file)).items()}


def evaluate(s: Scenario, trajectories: dict[str, Trajectory]) -> dict[str, dict[str, float]]:
    """Metrics of each run, by run name."""
    return {name: MEASURES[s.kind](s, tr) for name, tr in trajectories.items()}


def claims(s: Scenario, m: dict[str, dict[str, float]]) -> list[tuple[str, bool]]:
    """The paper's statements for this scenario, each with whether the metrics bear it out."""
    if s.kind == "step_load":
        r = m["nonlinear"]
        t_left = s.duration - s.load.start
        return [
            ("the 10 mm step settles before the load is applied", r["settling_time_s"] < s.load.start),
            ("the deviation under the 10 kN load recovers into the settle band",
             r["load_recovery_s"] < t_left),
        ]
    if s.kind == "pressure":
        nl, lin = m["with_refeeding"], m["linear"]
        p_ac = nl["p_acc_pa"]
        return [
            ("the refeeding circuit reduces the pressure ripple", nl["ripple_pa"] < lin["ripple_pa"]),
            ("with refeeding the low side stays near P_ac (>= 0.8 P_ac)", nl["min_p2_pa"] >= 0.8 * p_ac),
            ("the linear model's low side goes far below (< 0 Pa absolute)", lin["min_p2_pa"] < 0.0),
        ]
    if s.kind == "low_velocity":
        v_ramp = s.metrics["ramp_speed"]
        st, vi = m["stribeck"], m["viscous_only"]
        return [
            ("Stribeck friction makes the velocity oscillate (peak > 10x ramp speed, >= 3 slips)",
             st["peak_velocity_mps"] > 10 * v_ramp and st["slip_events"] >= 3),
            ("without Stribeck friction the ramp is followed smoothly (peak < 2x ramp speed)",
             vi["peak_velocity_mps"] < 2 * v_ramp),
        ]
    if s.kind == "fault":
        ok, bad = m["healthy"], m["leaking"]
        fault, p = fault_of(s), load_params()
        kip = getattr(p, fault.name)  # the healthy leakage coefficient the fault multiplies
        extra = kip * (fault.size * bad["hold_dp_pa"] - ok["hold_dp_pa"]) / p.pump_displacement
        return [
            ("the position loop hides most of it: the piston stays within 3 % of the step",
             bad["max_error_after_fault_m"] < 0.03 * abs(s.setpoint.value)),
            ("the motor turns faster to hold the load, by the extra leakage over the "
             "displacement (within 10 %)",
             abs(bad["hold_motor_speed_rad_s"] - ok["hold_motor_speed_rad_s"] - extra)
             < 0.1 * extra),
        ]
    fx, gv = m["fixed"], m["gain_variable"]
    return [("the gain-variable PID cuts the RMS tracking error by at least 30 %",
             gv["rms_error_m"] <= 0.7 * fx["rms_error_m"])]
