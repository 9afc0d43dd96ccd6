"""Bags a real drive's recording makes (tests/drive_bags.py: rosbags' own Writer, not this
project's), read as the fit reads them: header stamps whatever the bag timestamps, a wall-clock
epoch, jitter placed on the tick grid or refused as jitter, a hole refused as a gap, a drive
without a velocity sensor; and `eha fit` on such a bag."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from drive_bags import EPOCH_NS, headless_run, write_drive_bag

from eha_sim.bags.io import BagError
from eha_sim.bags.reference import trajectories
from eha_sim.experiments.fit import FitError, Record
from eha_sim.experiments.ticks import JITTER
from eha_sim.tools.bench import FIT_CHANGES, FIT_NOISE
from eha_sim.tools.fit import run_fit

EHA = str(Path(sys.executable).with_name("eha"))


@pytest.fixture(scope="module")
def truth(params):
    return params.with_(**{k: getattr(params, k) * f for k, f in FIT_CHANGES.items()})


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


def test_a_hole_in_the_ticks_is_refused_as_a_gap_with_its_size(tmp_path, run):
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, jitter_ns=50_000,
                          missing=range(300, 303))
    with pytest.raises(BagError, match=r"/eha/joint_states has a gap from 1767225600.299 s to "
                                        r"1767225600.303 s \(3 ticks missing\)"):
        trajectories(bag)
    t_ns = EPOCH_NS + np.delete(np.arange(20), [7, 8]) * 1_000_000 + 40_000
    with pytest.raises(FitError, match=r"gap: 2 ticks missing after 0.006000 s into the record"):
        Record.from_columns({"t_ns": t_ns, "t": t_ns * 1e-9, "voltage": np.zeros(18),
                             "position": np.zeros(18)})


@pytest.mark.slow("a fit: least squares over 1 s of a replayed plant")
def test_eha_fit_on_a_drive_s_bag_recovers_the_changed_parameters(tmp_path, run, params, truth):
    bag = write_drive_bag(tmp_path / "b", run, epoch_ns=EPOCH_NS, latency_ns=300_000,
                          jitter_ns=50_000, velocity=False)
    free = ["viscous_friction", "pump_internal_leakage"]
    result = run_fit(bag, free, out=tmp_path / "fitted.yaml")
    for e in result.estimates:
        assert e.value == pytest.approx(getattr(truth, e.key), rel=0.03), e
    bad = write_drive_bag(tmp_path / "bad", run, epoch_ns=EPOCH_NS, jitter_ns=400_000)
    r = subprocess.run([EHA, "fit", str(bad), "--free", "viscous_friction"], capture_output=True,
                       text=True, timeout=120, env=os.environ)
    assert r.returncode == 2 and "jitter beyond" in r.stderr and "Traceback" not in r.stderr, r.stderr
