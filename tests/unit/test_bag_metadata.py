"""metadata.yaml as `ros2 bag info` reads it. The ros2 command line is not on PyPI, so this
checks the fields rosbag2 Jazzy decodes (rosbag2_storage's YAML reading rules for version 9),
their types and their agreement with the bag, and the type hashes against the installed Jazzy
message packages' own type descriptions (by which rosbag2 matches a topic's type)."""

import pytest
from bag_helpers import check_metadata, clock_bag

from eha_sim.bags.reference import bags_dir


@pytest.mark.parametrize("name", sorted(p.name for p in bags_dir().iterdir() if p.is_dir()))
def test_reference_bags_have_what_ros2_bag_info_reads(name):
    check_metadata(bags_dir() / name, "mcap")


def test_a_sqlite3_bag_has_what_ros2_bag_info_reads(tmp_path):
    check_metadata(clock_bag(tmp_path / "b", 100, storage="sqlite3"), "sqlite3")
