"""The sensors between the plant and the measured signals: each property measured on a
recorded signal, seeded noise, and what the controller makes of what it receives."""

import math

import numpy as np
import pytest

from eha_controller import PositionController
from eha_sim.experiments.closed_loop import run_closed_loop
from eha_sim.experiments.profiles import Profile
from eha_sim.experiments.scenarios import controller_config
from eha_sim.model.params import config_dir, load_sensors
from eha_sim.model.sensors import CHANNELS, SensorError, Sensors, SensorSpec, sensor_specs
from eha_sim.solvers.plant import EhaPlant

DT = 1e-3
STEP = Profile(kind="step", start=0.05, value=0.005)
LOAD = Profile(kind="step", start=0.6, value=1e4)


def run(params, sensors, duration=1.0, **controller):
    return run_closed_loop(EhaPlant(params), PositionController(controller_config(controller)),
                           STEP, LOAD, duration, DT, sensors)


def signal(values, spec, seed=0, channel="p1"):
    """A sensor's output for a sequence of true values, one per tick."""
    s = Sensors({channel: spec}, DT, seed)
    return np.array([s.measure({c: v for c in CHANNELS}, k * DT)[channel]
                     for k, v in enumerate(values)])


def test_ideal_sensors_leave_the_loop_as_it_was(params):
    plain = run(params, None)
    ideal = run(params, Sensors(load_sensors()[0], DT))
    for c in ("position", "p1", "voltage"):
        assert np.array_equal(plain[c], ideal[c])
    assert np.array_equal(ideal["measured_position"], ideal["position"])


def test_noise_has_its_standard_deviation_and_its_seed(params):
    sigma = 2e-6
    tr = run(params, Sensors({"position": SensorSpec(noise=sigma)}, DT, seed=3))
    error = tr["measured_position"] - tr["position"]
    assert np.std(error) == pytest.approx(sigma, rel=0.1)
    assert abs(np.mean(error)) < 4 * sigma / math.sqrt(len(error))
    again = run(params, Sensors({"position": SensorSpec(noise=sigma)}, DT, seed=3))
    other = run(params, Sensors({"position": SensorSpec(noise=sigma)}, DT, seed=4))
    assert np.array_equal(again["measured_position"], tr["measured_position"])
    assert not np.array_equal(other["measured_position"], tr["measured_position"])
    # the controller acted on the noisy reading: the piston moved differently
    assert not np.array_equal(other["position"], tr["position"])


def test_a_sensors_noise_does_not_depend_on_the_others():
    spec = SensorSpec(noise=1.0)
    alone = Sensors({"p1": spec}, DT, 7)
    both = Sensors({"p1": spec, "p2": spec}, DT, 7)
    values = {c: 0.0 for c in CHANNELS}
    assert [alone.measure(values, 0.0)["p1"] for _ in range(5)] == \
        [both.measure(values, 0.0)["p1"] for _ in range(5)]


def test_quantisation_lands_every_reading_on_its_step(params):
    q = 1.5e-6
    tr = run(params, Sensors({"position": SensorSpec(resolution=q)}, DT))
    m = tr["measured_position"]
    assert np.allclose(m / q, np.round(m / q), atol=1e-9)
    assert np.abs(m - tr["position"]).max() <= q / 2 + 1e-15
    assert np.min(np.diff(np.unique(m))) == pytest.approx(q)  # the step itself is seen


def test_the_delay_is_its_ticks(params):
    tr = run(params, Sensors({"p1": SensorSpec(delay=3)}, DT))
    assert np.array_equal(tr["measured_p1"][3:], tr["p1"][:-3])
    assert np.all(tr["measured_p1"][:3] == tr["p1"][0])


def test_the_lag_has_its_time_constant_from_a_step():
    bandwidth = 50.0
    tau = 1 / (2 * math.pi * bandwidth)
    y = signal(np.r_[0.0, np.ones(200)], SensorSpec(bandwidth=bandwidth))
    k = np.argmax(y >= 1 - math.exp(-1))  # 63.2 % of the step
    assert (k - 1) * DT == pytest.approx(tau, abs=DT)
    assert y[-1] == pytest.approx(1.0, rel=1e-6)


def test_the_range_saturates_and_the_offset_adds():
    y = signal(np.linspace(-2.0, 2.0, 41), SensorSpec(offset=0.5, low=-1.0, high=1.0))
    assert y.min() == -1.0 and y.max() == 1.0
    assert y[20] == 0.5  # 0 read as the offset


def test_a_position_offset_moves_the_piston_not_the_reading(params):
    """A reading off by b is the ideal loop on the setpoint minus b: the piston settles b
    away from where the ideal loop puts it (to rounding), the reading where the piston was."""
    bias = 1e-3
    tr = run(params, Sensors({"position": SensorSpec(offset=bias)}, DT, 0))
    shifted = run_closed_loop(EhaPlant(params), PositionController(controller_config({})),
                              Profile(kind="step", start=STEP.start, value=STEP.value,
                                      offset=-bias), LOAD, 1.0, DT)
    assert np.abs(tr["position"] - shifted["position"]).max() < 1e-9
    assert tr["position"][-1] == pytest.approx(STEP.value - bias, abs=1e-4)  # friction's share


def test_velocity_from_the_measured_position_drives_eq_11(params):
    """With velocity_source position, K_v follows the position's derivative: a velocity
    sensor that reads nonsense changes nothing."""
    kw = dict(mode="gain_variable", velocity_source="position")
    wrong = Sensors({"velocity": SensorSpec(offset=1.0)}, DT)
    a, b = run(params, None, 0.3, **kw), run(params, wrong, 0.3, **kw)
    assert np.array_equal(a["position"], b["position"])
    assert a["kv"].min() < 1.5 < a["kv"].max()  # K_v moved: the piston's speed was seen
    c = run(params, wrong, 0.3, mode="gain_variable")  # from the (wrong) velocity sensor
    assert not np.array_equal(a["position"], c["position"])


def test_the_realistic_file_holds_real_sensors(params):
    specs, seed = load_sensors(config_dir() / "sensors_realistic.yaml")
    assert not specs["position"].ideal and specs["velocity"].ideal and seed == 1
    ideal = run(params, None, duration=0.5)
    tr = run(params, Sensors(specs, DT, seed), duration=0.5, velocity_source="position")
    # the loop still follows the step as with ideal sensors, within a tenth of a millimetre
    assert np.abs(tr["position"] - ideal["position"])[200:].max() < 1e-4
    assert np.std(tr["measured_p1"] - tr["p1"]) > 1e4  # and the pressures read as a real one


@pytest.mark.parametrize("values, words", [
    ({"position_sensor.noise": -1.0}, "noise=-1.0: must be >= 0"),
    ({"p1_sensor.delay": 1.5}, "delay=1.5: must be an integer"),
    ({"p1_sensor.low": 1.0, "p1_sensor.high": 0.0}, "the range is"),
    ({"p1_sensor.nois": 1.0}, "unknown p1_sensor key"),
    ({"sensor_seed": -2}, "sensor_seed=-2"),
])
def test_bad_sensor_settings_are_refused_by_name(values, words):
    with pytest.raises(SensorError, match=words):
        sensor_specs(values)
