"""The discrete PID and the gain-variable PID of eq. (11)."""

import math

import numpy as np
import pytest

from eha_controller import GainError, PidConfig, PositionController, gain_factor

BASE = dict(mode="fixed", kp=1000.0, ki=0.0, kd=0.0, derivative_filter_time=1e-3,
            output_limit=10.0, gain_k1=9.0, gain_t=1000.0, scaled_terms="p",
            velocity_source="state", hold_band=0.0, hold_push=0.25, hold_speed=1e-3,
            hold_delay=0.05)


def ctrl(**kw):
    return PositionController(PidConfig(**{**BASE, **kw}))


def test_proportional_and_limit():
    c = ctrl()
    assert c.update(0.002, 0.0, 0.0, 1e-3) == pytest.approx(2.0)
    assert c.update(1.0, 0.0, 0.0, 1e-3) == 10.0
    assert c.update(-1.0, 0.0, 0.0, 1e-3) == -10.0


def test_integral_accumulates_and_anti_windup_stops_it_in_saturation():
    c = ctrl(kp=0.0, ki=100.0)
    for _ in range(100):
        u = c.update(0.01, 0.0, 0.0, 1e-3)
    assert u == pytest.approx(100.0 * 0.01 * 0.1)  # ki * e * t
    c = ctrl(kp=1000.0, ki=1000.0)
    for _ in range(5000):  # 5 s of a saturated output
        assert c.update(1.0, 0.0, 0.0, 1e-3) == 10.0
    # once the error reverses the output leaves saturation at once: no wound-up integral
    assert c.update(-0.001, 0.0, 0.0, 1e-3) < 10.0
    assert abs(c._integral) <= 10.0


def test_derivative_is_filtered_and_acts_on_the_measurement():
    c = ctrl(kp=0.0, kd=1.0, derivative_filter_time=1e-2, output_limit=1e9)
    c.update(0.0, 0.0, 0.0, 1e-3)
    u1 = c.update(5.0, 0.0, 0.0, 1e-3)   # setpoint step: no derivative kick
    assert u1 == 0.0
    u = c.update(5.0, 0.001, 0.0, 1e-3)  # measurement moves 1 mm in 1 ms: raw rate 1 m/s
    assert u == pytest.approx(-1.0 * 1e-3 / (1e-2 + 1e-3))  # first-order filter, backward Euler
    for _ in range(200):                 # a steady ramp of the measurement at 1 m/s
        x = c._last_meas + 1e-3
        u = c.update(5.0, x, 0.0, 1e-3)
    assert u == pytest.approx(-1.0, rel=1e-6)


def test_gain_factor_of_eq_11():
    assert gain_factor(0.0, 9.0, 1000.0) == 10.0
    assert gain_factor(-1e-3, 9.0, 1000.0) == pytest.approx(1 + 9 * math.exp(-1))
    assert gain_factor(1.0, 9.0, 1000.0) == pytest.approx(1.0)


def test_gain_variable_scales_only_the_chosen_terms():
    e, v = 0.001, 2e-4
    kv = gain_factor(v, 9.0, 1000.0)
    c = ctrl(mode="gain_variable", ki=0.0)
    assert c.update(e, 0.0, v, 1e-3) == pytest.approx(kv * 1000.0 * e)
    assert c.kv == pytest.approx(kv)
    # scaled_terms "i": P unscaled, the integral grows kv times faster
    c = ctrl(mode="gain_variable", kp=0.0, ki=100.0, scaled_terms="i")
    assert c.update(e, 0.0, v, 1e-3) == pytest.approx(kv * 100.0 * e * 1e-3)
    # fixed mode ignores K_v
    c = ctrl(mode="fixed")
    assert c.update(e, 0.0, 0.0, 1e-3) == pytest.approx(1000.0 * e)


def test_a_resting_setpoint_is_held_without_pushing_a_stuck_piston_through_its_friction():
    """hold_band > 0: once the setpoint has rested hold_delay, K_v = 1; inside the band at
    standstill the integral stands still and the P term stays within hold_push; outside the
    band, or moving, the PID acts as it would; a new setpoint is not held before hold_delay."""
    c = ctrl(mode="gain_variable", ki=100.0, kd=0.0, hold_band=30e-6, output_limit=1e3)
    u0 = c.update(10e-6, 0.0, 0.0, 1e-3)  # a new setpoint: eq. (11) at standstill, K_v = 10
    assert u0 == pytest.approx(10 * 1000.0 * 10e-6 + 100.0 * 10e-6 * 1e-3) and not c.holding
    for _ in range(60):  # 60 ms at rest: held
        u = c.update(10e-6, 0.0, 0.0, 1e-3)
    assert c.holding and c.kv == 1.0
    integral = c._integral
    assert c.update(10e-6, 0.0, 0.0, 1e-3) == pytest.approx(1000.0 * 10e-6 + integral)
    assert c._integral == integral  # stands still
    stiff = ctrl(mode="fixed", kp=1e5, hold_band=30e-6, output_limit=1e3)
    for _ in range(60):
        u = stiff.update(20e-6, 0.0, 0.0, 1e-3)
    assert u == pytest.approx(0.25)  # 2 V of P bounded to hold_push
    assert stiff.update(20e-6, 0.0, 2e-3, 1e-3) == pytest.approx(2.0)  # moving: not held
    assert stiff.update(40e-6, 0.0, 0.0, 1e-3) == pytest.approx(4.0)  # a new setpoint
    assert stiff.update(40e-6, 0.0, 0.0, 1e-3) == pytest.approx(4.0)  # ... not at rest yet
    off = ctrl(mode="fixed", kp=1e5, output_limit=1e3)  # hold_band 0: the plain PID
    for _ in range(60):
        u = off.update(20e-6, 0.0, 0.0, 1e-3)
    assert u == pytest.approx(2.0) and not off.holding


def test_zero_dt_holds_the_integral_and_gives_no_nan():
    c = ctrl(ki=100.0, kd=1.0)
    u = c.update(0.001, 0.0, 0.0, 0.0)
    assert math.isfinite(u) and c._integral == 0.0


@pytest.mark.parametrize("key,value,match", [
    ("mode", "adaptive", "mode"), ("kp", -1.0, "kp"), ("ki", float("nan"), "ki"),
    ("output_limit", 0.0, "output_limit"), ("scaled_terms", "px", "scaled_terms"),
    ("scaled_terms", "", "scaled_terms"),
])
def test_invalid_settings_are_refused(key, value, match):
    with pytest.raises(GainError, match=match):
        PidConfig(**{**BASE, key: value})
    with pytest.raises(GainError, match="unknown controller key"):
        PidConfig.from_dict({**BASE, "kq": 1.0})


def test_the_command_shaper_limits_rate_and_acceleration_and_arrives_at_rest():
    from eha_controller.shaping import CommandShaper

    dt, target = 1e-3, 0.045
    sh = CommandShaper(0.2, 3.0)
    sh.reset(0.0)
    ys = [sh.update(target, dt) for _ in range(600)]
    v = np.diff([0.0, *ys]) / dt
    assert np.abs(v).max() <= 0.2 + 1e-12  # the rate limit
    acc = np.abs(np.diff(v)) / dt
    arrival = ys.index(target)
    assert np.delete(acc, arrival - 1).max() <= 3.0 * (1 + 1e-9)  # the acceleration limit
    assert acc[arrival - 1] <= 3.0 * 1.2  # the last step lands on the target (discrete)
    assert max(ys) == target and ys[-1] == target and sh.velocity == 0.0  # no overshoot, at rest
    # a triangle/trapezoid: 0.045 m at 0.2 m/s and 3 m/s^2 takes d/v + v/a = 0.292 s
    assert abs(ys.index(target) * dt - (target / 0.2 + 0.2 / 3.0)) < 5e-3
    off = CommandShaper(0.0, 0.0)
    off.reset(0.0)
    assert off.update(target, dt) == target  # off: the command as it is


@pytest.mark.parametrize("gap", [0.13, 0.5])
def test_a_stall_is_stepped_over_bumplessly(gap):
    """A controller (or plant) stopped for `gap` s while a load sags the piston 2.3 mm: the
    first update after it integrates one period, not the whole gap, and the derivative starts
    afresh instead of kicking on the distance moved; a dropped frame or two keeps its gap."""
    from eha_controller.pid import STALL_S

    kw = dict(kp=40000.0, ki=20000.0, kd=600.0, output_limit=270.0)
    c = ctrl(**kw)
    for _ in range(200):  # at rest on the setpoint, a steady integral
        rest = c.update(0.01, 0.01, 0.0, 1e-3)
    c._integral = rest = 5.0  # as under a load
    error = 2.3e-3
    dt = c.step_over(gap, 1e-3)
    u = c.update(0.01, 0.01 - error, 0.0, dt)
    assert dt == 1e-3
    assert u == pytest.approx(kw["kp"] * error + rest + kw["ki"] * error * 1e-3)
    naive = ctrl(**kw)
    for _ in range(200):
        naive.update(0.01, 0.01, 0.0, 1e-3)
    naive._integral = 5.0
    assert naive.update(0.01, 0.01 - error, 0.0, gap) > u + kw["ki"] * error * (gap - 2e-3)
    assert c.step_over(3e-3, 1e-3) == 3e-3 and c.step_over(STALL_S, 1e-3) == STALL_S
    assert c.step_over(0.1, 0.05) == 0.1  # at 20 Hz a dropped frame is no stall
