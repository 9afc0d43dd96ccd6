"""Bags a real drive's recording makes (tests/drive_bags.py: rosbags' own Writer, not this
project's), read as the fit reads them: header stamps whatever the bag timestamps, a wall-clock
epoch, jitter placed on the tick grid or refused as jitter, a hole a gap to the readers and left
out by the fit, with late states, missed commands and dropouts; a drive without a velocity
sensor; and `eha fit` on such a bag."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import copy_bag
from drive_bags import EPOCH_NS, headless_run, write_drive_bag
from fit_helpers import holds

from eha_sim.bags.io import BagError
from eha_sim.bags.reference import trajectories
from eha_sim.experiments.fit import FitError, Record, Replay, fit, left_out
from eha_sim.experiments.ticks import JITTER
from eha_sim.tools.bench import FIT_CHANGES, FIT_NOISE
from eha_sim.tools.fit import run_fit

EHA = str(Path(sys.executable).with_name("eha"))


FREE = ["viscous_friction", "pump_internal_leakage"]  # what the fits here free


@pytest.fixture(scope="module")
def truth(params):
    """The plant the bags record: only what the fits free is changed (a change not freed would
    bias the estimates of a correct fit, and hide a biased one)."""
    return params.with_(**{k: getattr(params, k) * FIT_CHANGES[k] for k in FREE})


@pytest.fixture(scope="module")
def run(truth):
    return headless_run(truth, duration=1.0, noise=FIT_NOISE, seed=3)


def test_header_stamps_from_a_wall_clock_with_jitter_and_receive_times_read_exactly(tmp_path, run):
    """Each command filed 0.6 ms after the state it answers (bag timestamps), stamps at
    1.77e9 s with +/-50 us of jitter: every tick joins its state, pressures and command."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, seed=1)
    data = trajectories(bag)[""].data
    assert len(data["t_ns"]) == len(run["t"]) and data["t_ns"][0] - EPOCH_NS <= 50_000
    for col in ("position", "velocity", "motor_speed", "p1", "p2", "p_acc", "voltage", "force"):
        assert np.array_equal(data[col], run[col]), col
    record = Record.from_columns(data)
    # the grid's period from the stamps: jitter / sqrt(ticks) / ticks, ns off the drive's 1 ms
    assert record.dt == pytest.approx(1e-3, rel=1e-5)
    assert np.allclose(record.t, np.arange(len(run["t"])) * record.dt, rtol=0, atol=1e-12)


def test_what_the_plant_applied_is_the_input_where_the_bag_has_it(tmp_path, run):
    """A real-time plant steps on the command before when the answer to the last state is
    late, and holds the force from the load's last message: the bag's commands (here the
    answer to each state, one tick ahead of what was applied at a third of the ticks) and
    force samples (every 10 ticks) are not what it applied. /eha/applied_input is: the
    fit's inputs taken from it at every tick it covers, the commands and the held force at the
    last."""
    rng = np.random.default_rng(5)
    ahead = rng.random(len(run["t"])) < 1 / 3
    commands = np.where(ahead, np.roll(run["voltage"], -1), run["voltage"])
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, force_every=10, commands=commands, applied=True, seed=2)
    data = trajectories(bag)[""].data
    assert np.array_equal(data["voltage"], commands)  # the commands as sent
    assert np.array_equal(data["applied_voltage"][:-1], run["voltage"][:-1])
    assert np.array_equal(data["applied_force"][:-1], run["force"][:-1])
    assert np.isnan(data["applied_voltage"][-1])
    record = Record.from_columns(data)
    assert np.array_equal(record.voltage[:-1], run["voltage"][:-1]) and record.voltage[-1] == commands[-1]
    assert np.array_equal(record.force, run["force"])
    assert record.force_every == 1  # each tick's force is known
    without = trajectories(write_drive_bag(tmp_path / "c", run, epoch_ns=EPOCH_NS,
                                           commands=commands))[""].data
    assert np.array_equal(Record.from_columns(without).voltage, commands)


def test_a_drive_without_a_velocity_sensor_leaves_the_velocity_out(tmp_path, run):
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, velocity=False)
    data = trajectories(bag)[""].data
    assert np.isnan(data["velocity"]).all() and np.isnan(data["motor_speed"]).all()
    record = Record.from_columns(data)
    assert set(record.measured) == {"position", "p1", "p2"}


def test_jitter_beyond_the_grid_s_tolerance_is_refused_as_jitter(tmp_path, run):
    late = round(JITTER * 1e6) + 100_000  # 350 us
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, jitter_ns=late, seed=2)
    with pytest.raises(BagError, match=r"us off its tick at .* s into the record: jitter beyond "
                                        r"the 25% of a [0-9.]+ ms tick"):
        trajectories(bag)


def test_a_first_stamp_far_off_its_tick_does_not_shift_the_grid_under_the_others(tmp_path, run):
    """The first state stamped 0.23 ms late (a drive's first sample, read late), the others
    within +/-60 us: each stamp is on its tick (a grid through the first stamp would put a
    third of the others beyond the tolerance), for the readers and for `eha fit`."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, jitter_ns=60_000,
                          late={0: 230_000}, seed=1)
    data = trajectories(bag)[""].data
    assert len(data["t_ns"]) == len(run["t"]) and data["t_ns"][0] - EPOCH_NS > 200_000
    assert np.array_equal(data["position"], run["position"])
    record = Record.from_columns(data)
    assert len(record.t) == len(run["t"]) and not np.isnan(record.measured["position"]).any()


def test_a_hole_in_the_ticks_is_a_gap_with_its_size_to_the_readers_and_a_hole_to_the_fit(tmp_path, run):
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, jitter_ns=50_000,
                          missing=range(300, 303))
    with pytest.raises(BagError, match=r"/eha/joint_states has a gap from 1767225600.299 s to "
                                        r"1767225600.303 s \(3 ticks missing\)"):
        trajectories(bag)
    t_ns = EPOCH_NS + np.delete(np.arange(20), [7, 8]) * 1_000_000 + 40_000
    record = Record.from_columns({"t_ns": t_ns, "t": t_ns * 1e-9, "voltage": np.ones(18),
                                  "position": np.zeros(18), "force": np.arange(18.0)})
    assert len(record.t) == 20 and np.isnan(record.measured["position"][[7, 8]]).all()
    assert record.force[[6, 7, 8, 9]].tolist() == [6.0, 6.0, 6.0, 7.0]  # held over the hole
    assert record.lacking() == {"state": 2, "command": 0, "dropout": 0}


# What a real-time loop and a drive's sensors leave out: a hole of 3 ticks, a state 0.6 ms late
# (placed on the tick it is late for) and one 1 ms late (on the next one's tick: both left out),
# 20 ticks without a command, 40 without pressures.
HOLES = {"missing": range(300, 303), "late": {500: 600_000, 650: 1_000_000},
         "no_command": range(700, 720), "no_pressure": range(800, 840)}


def test_what_a_drive_or_a_real_time_loop_left_out_is_read_as_holes_and_counted(tmp_path, run):
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, seed=4, **HOLES)
    with pytest.raises(BagError, match="jitter beyond"):  # the readers': the late state
        trajectories(bag)
    record = Record.from_columns(trajectories(bag, holes=True)[""].data)
    assert len(record.t) == len(run["t"])
    assert record.lacking() == {"state": 3 + 2, "command": 20, "dropout": 2 * 40}
    lacks = np.isnan(record.measured["position"])
    assert np.nonzero(lacks)[0].tolist() == [300, 301, 302, 650, 651]
    assert record.voltage[500] == run["voltage"][500]  # the late state's command with it
    kept = ~lacks
    assert np.array_equal(record.measured["position"][kept], run["position"][kept])
    assert np.isnan(record.voltage[700:720]).all() and np.isnan(record.measured["p1"][800:840]).all()


def test_a_record_with_too_little_left_is_refused_saying_what_it_lacks(params):
    n = 400
    voltage = np.where(np.arange(n) % 20 == 0, 1.0, np.nan)  # a command every 20th tick only
    record = Record.from_columns({"t": np.arange(n) * 1e-3, "voltage": voltage,
                                  "position": np.zeros(n)})
    with pytest.raises(FitError, match=r"too little of the record remains to fit: 0 segment\(s\) "
                                       r"of its 400 ticks \(0 ticks without a state, 380 without "
                                       r"a command"):
        fit(record, params, ["viscous_friction"])


def test_the_fit_says_what_it_leaves_out_of_a_record_with_holes(tmp_path, run, params):
    """Segments split at the holes, none started where a signal is missing, and the warning
    counts what was left out."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, seed=4, **HOLES)
    replay = Replay(Record.from_columns(trajectories(bag, holes=True)[""].data), params, FREE,
                    segment=0.2, settle=0.01)
    starts = [a for a, _ in replay.segments]
    assert not {300, 301, 302, 650, 651, *range(700, 720), *range(800, 840)} & set(starts)
    assert all(not (a < k < b) for a, b in replay.segments for k in (300, 650, 700)), \
        replay.segments  # no segment runs over a tick whose input it does not know
    (said,) = left_out(replay)
    assert said.startswith("left out: 5 ticks without a recorded state") and \
        "20 without a command" in said and "80 samples of a sensor dropout" in said, said


def test_a_force_at_a_lower_rate_is_held_and_said(tmp_path, run, params):
    """The load node's own rate, 100 Hz: held from each sample's stamp, and the fit warns.
    Four samples lost after the first (the load node's timer starting late, 50 ms into a 1 s
    record) leave the rate said at 100 Hz."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, force_every=10, seed=4)
    record = Record.from_columns(trajectories(bag, holes=True)[""].data)
    assert record.force_every == 10
    late = copy_bag(bag, tmp_path / "late", lambda topic, t: topic != "/eha/external_force"
                    or not EPOCH_NS + 5e6 < t < EPOCH_NS + 45e6)
    assert Record.from_columns(trajectories(late, holes=True)[""].data).force_every == 10
    held = np.repeat(run["force"][::10], 10)[:len(run["force"])]
    assert np.array_equal(record.force, held)
    (said,) = left_out(Replay(record, params, FREE, segment=0.2, settle=0.01))
    assert said.startswith("the external force is sampled every 10 ticks (100 Hz) and held "
                           "between: a change of the load is seen up to 9 ms late"), said


@pytest.mark.slow("a fit: least squares over 1 s of a replayed plant")
def test_eha_fit_around_the_holes_recovers_the_changed_parameters(tmp_path, run, truth):
    """The bag of HOLES without a piston velocity sensor: a segment restarted after a hole
    starts where the position is quiet (not in the 10 kN load step's transient, where the
    smoothed rate is 0.2-0.4 m/s off); the estimates within 3 %, each interval holding the
    truth (at 99.9 %: `fit_helpers.holds`), and what was left out said."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, piston_velocity=False, seed=4, **HOLES)
    result = run_fit(bag, FREE, out=tmp_path / "fitted.yaml")
    for e in result.estimates:
        true = getattr(truth, e.key)
        assert e.value == pytest.approx(true, rel=0.03, abs=0) and holds(e.low, e.high, true), e
    assert result.warnings[0].startswith("left out: 5 ticks without a recorded state")


@pytest.mark.slow("a fit: least squares over 1 s of a replayed plant")
def test_eha_fit_without_pressure_sensors_gives_intervals_that_hold_the_truth(tmp_path, run, truth):
    """No pressure topics: each segment's chambers start from the piston's force balance (the
    low side at the accumulator's pressure) with offsets of the static friction's size. What
    the record cannot tell shows in the intervals: on this record the estimates are 3.3 % and
    7.5 % off, their intervals +/-3 % and +/-6 % (the leakage's 95 % one misses the truth by
    0.4 %), and each holds the truth at 99.9 %. Not the nonsense of a fit that starts the
    chambers at the accumulator's pressure (4x, 0.13x, 14x with tight intervals)."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, jitter_ns=50_000,
                          piston_velocity=False, pressures=False, seed=4)
    for e in run_fit(bag, FREE, out=tmp_path / "fitted.yaml").estimates:
        true = getattr(truth, e.key)
        assert e.value == pytest.approx(true, rel=0.1, abs=0) and holds(e.low, e.high, true), e
        assert e.high - e.low > 0.05 * true, e  # not a tight interval: the starts are unsure


@pytest.mark.slow("two fits: least squares over 1 s of a replayed plant")
def test_eha_fit_on_a_drive_s_bag_recovers_the_changed_parameters(tmp_path, run, params, truth):
    """Receive-time bag stamps, a wall-clock epoch with jitter. Without a piston velocity
    sensor (the motor speed measured, as a BLDC drive's resolver gives it) the estimates are
    within 3 %; without any velocity signal (leakage then comes out ~13 % off on this record)
    each interval still holds the truth (at 99.9 %)."""
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, piston_velocity=False, seed=4)
    result = run_fit(bag, FREE, out=tmp_path / "fitted.yaml")
    for e in result.estimates:
        assert e.value == pytest.approx(getattr(truth, e.key), rel=0.03, abs=0), e
    bag = write_drive_bag(tmp_path / "nv", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, velocity=False, seed=4)
    for e in run_fit(bag, FREE, out=tmp_path / "nv.yaml").estimates:
        true = getattr(truth, e.key)
        assert holds(e.low, e.high, true), e
    bad = write_drive_bag(tmp_path / "bad", run, epoch_ns=EPOCH_NS, jitter_ns=400_000)
    r = subprocess.run([EHA, "fit", str(bad), "--free", "viscous_friction"], capture_output=True,
                       text=True, timeout=120, env=os.environ)
    assert r.returncode == 2 and "jitter beyond" in r.stderr and "Traceback" not in r.stderr, r.stderr
