"""Bags written with rosbags: both storages, streamed to disk, refused overwrite, clear errors."""

import pytest
from bag_helpers import clock_bag

from eha_msgs_py.cdr import stamp_ns
from eha_sim.bags.io import BagError, BagWriter, read_messages, read_raw
from eha_sim.tools.ros_run import rss_mb


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_both_storages_round_trip(tmp_path, storage):
    clock_bag(tmp_path / "b", 100, storage=storage)
    got = list(read_messages(tmp_path / "b"))
    assert [t for _, t, _ in got] == [k * 10**6 for k in range(100)]
    assert got[42][2].clock.nanosec == 42 * 10**6
    assert stamp_ns(next(read_raw(tmp_path / "b"))[3]) == 0


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_memory_stays_flat_over_a_long_recording(tmp_path, storage):
    """300 000 messages (~40 MB, a 1 kHz contract for minutes): memory grows while the first
    chunks and caches fill, then not with what is written."""
    w = BagWriter(tmp_path / "long", storage)
    w.add_topic("/eha/joint_states", "sensor_msgs/msg/JointState")
    payload = bytes(120)
    rss = {}
    for k in range(300_000):
        if k in (0, 100_000):
            rss[k] = rss_mb()
        w.write("/eha/joint_states", k * 10**6, payload)
    rss["end"] = rss_mb()
    w.close()
    size = sum(f.stat().st_size for f in (tmp_path / "long").rglob("*") if f.is_file())
    assert size > 300_000 * 120
    assert rss["end"] - rss[0] < 20, rss  # MB, far below the 40 MB written
    assert rss["end"] - rss[100_000] < 4, rss  # the last 200 000 (~27 MB): nothing kept


def test_a_bag_is_never_overwritten_and_bad_input_is_explained(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "x")
    with pytest.raises(BagError, match="storage='tape'"):
        BagWriter(tmp_path / "y", "tape")
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        list(read_messages(tmp_path / "missing"))


def test_a_bag_recorded_in_two_namespaces_reads_as_one_run_per_actuator(tmp_path):
    from eha_msgs_py import cdr
    from eha_sim.bags.reference import trajectories

    w = BagWriter(tmp_path / "b")
    for ns, x0 in (("/left", 0.01), ("/right", -0.005)):
        w.add_topic(f"{ns}/eha/joint_states", "sensor_msgs/msg/JointState")
        for k in range(3):
            w.write(f"{ns}/eha/joint_states", k * 1_000_000, cdr.joint_state(
                k * 1_000_000, (x0 + k * 1e-6, 0.0), (0.0, 0.0), (0.0, 0.0),
                (f"{ns[1:]}_piston", f"{ns[1:]}_motor"), "eha"))
    w.close()
    tr = trajectories(tmp_path / "b")
    assert sorted(tr) == ["left", "right"]
    assert tr["left"]["position"][2] == 0.01 + 2e-6 and tr["right"]["position"][0] == -0.005


def test_load_runs_reads_a_bag_once_for_its_runs_and_names_a_run_it_lacks(tmp_path):
    """The reference bag of two runs gives both (as load_run does one by one); a copy of it
    with one run left out gives that one and says which it lacks; a run no bag holds is a
    BagError naming it."""
    import numpy as np

    from eha_sim.bags.reference import bags_dir, load_run, load_runs

    both = load_runs(bags_dir(), "refeeding", ("linear", "with_refeeding"))
    one = load_run(bags_dir(), "refeeding", "linear")
    assert list(both) == ["linear", "with_refeeding"]
    assert np.array_equal(both["linear"]["p1"], one["p1"])
    w = BagWriter(tmp_path / "refeeding")
    for topic, msgtype, t_ns, data in read_raw(bags_dir() / "refeeding"):
        if topic.startswith("/linear/"):
            if topic not in w.counts:
                w.add_topic(topic, msgtype)
            w.write(topic, t_ns, data)
    w.close()
    assert np.array_equal(load_runs(tmp_path, "refeeding", ["linear"])["linear"]["p1"], one["p1"])
    with pytest.raises(BagError, match="no run with_refeeding in this bag"):
        load_runs(tmp_path, "refeeding", ["with_refeeding"])
    with pytest.raises(BagError, match="no bag of refeeding/nope"):
        load_runs(tmp_path, "refeeding", ["nope"])
