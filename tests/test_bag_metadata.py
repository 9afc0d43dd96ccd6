"""metadata.yaml as `ros2 bag info` reads it. The ros2 command line is not on PyPI, so this
checks the fields rosbag2 Jazzy decodes (rosbag2_storage's YAML reading rules for version 9),
their types and their agreement with the bag, and the type hashes against the installed Jazzy
message packages' own type descriptions (by which rosbag2 matches a topic's type)."""

import json
import os
import sys
from pathlib import Path

import pytest
import yaml
from test_bag import clock_bag

from eha_sim.bag import read_raw
from eha_sim.reference_bags import bags_dir

QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan",
            "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
# the words rosbag2 Jazzy reads for each QoS policy (rosbag2_storage's qos YAML)
QOS_WORDS = {"history": {"system_default", "keep_last", "keep_all", "unknown"},
             "reliability": {"system_default", "reliable", "best_effort", "unknown", "best_available"},
             "durability": {"system_default", "transient_local", "volatile", "unknown", "best_available"},
             "liveliness": {"system_default", "automatic", "manual_by_topic", "unknown",
                            "best_available"}}


def valid_qos(q: dict) -> bool:
    durations = all(set(q[k]) == {"sec", "nsec"} and is_int(q[k]["sec"]) and is_int(q[k]["nsec"])
                    for k in ("deadline", "lifespan", "liveliness_lease_duration"))
    words = all(q[k] in allowed for k, allowed in QOS_WORDS.items())
    return (set(q) == QOS_KEYS and durations and words and is_int(q["depth"])
            and isinstance(q["avoid_ros_namespace_conventions"], bool))


def jazzy_type_hash(msgtype: str) -> str:
    """RIHS01 hash of `pkg/msg/Name` from the package's type description in the ament prefix."""
    prefixes = os.environ.get("AMENT_PREFIX_PATH", sys.prefix).split(os.pathsep)
    for prefix in prefixes:
        path = Path(prefix, "share", *msgtype.split("/")).with_suffix(".json")
        if path.exists():
            hashes = json.loads(path.read_text())["type_hashes"]
            return next(h["hash_string"] for h in hashes if h["type_name"] == msgtype)
    raise AssertionError(f"no type description of {msgtype} under {prefixes}")


def is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def check_metadata(bag: Path, storage: str) -> None:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == storage
    assert is_int(info["duration"]["nanoseconds"])
    assert is_int(info["starting_time"]["nanoseconds_since_epoch"])
    assert isinstance(info["compression_format"], str) and isinstance(info["compression_mode"], str)
    assert info["custom_data"] is None or isinstance(info["custom_data"], dict)
    assert isinstance(info["ros_distro"], str)
    files = info["relative_file_paths"]
    assert files and all((bag / f).is_file() for f in files)
    assert [f["path"] for f in info["files"]] == files
    for f in info["files"]:
        assert is_int(f["message_count"]) and is_int(f["duration"]["nanoseconds"])
        assert is_int(f["starting_time"]["nanoseconds_since_epoch"])

    counts: dict[str, int] = {}
    first = last = None
    for topic, _, t, _ in read_raw(bag):
        counts[topic] = counts.get(topic, 0) + 1
        first = t if first is None else min(first, t)
        last = t if last is None else max(last, t)
    topics = info["topics_with_message_count"]
    listed = {t["topic_metadata"]["name"]: t["message_count"] for t in topics}
    assert {name: n for name, n in listed.items() if n} == counts  # a topic may have none
    assert info["message_count"] == sum(counts.values()) == sum(f["message_count"] for f in info["files"])
    assert info["starting_time"]["nanoseconds_since_epoch"] == first
    assert info["duration"]["nanoseconds"] == last - first
    for t in topics:
        meta = t["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == jazzy_type_hash(meta["type"]), meta["type"]
        qos = meta["offered_qos_profiles"]  # version 9: a list of profiles, not a string
        assert isinstance(qos, list) and qos and all(map(valid_qos, qos)), (meta["name"], qos)


@pytest.mark.parametrize("name", sorted(p.name for p in bags_dir().iterdir() if p.is_dir()))
def test_reference_bags_have_what_ros2_bag_info_reads(name):
    check_metadata(bags_dir() / name, "mcap")


def test_a_sqlite3_bag_has_what_ros2_bag_info_reads(tmp_path):
    check_metadata(clock_bag(tmp_path / "b", 100, storage="sqlite3"), "sqlite3")
