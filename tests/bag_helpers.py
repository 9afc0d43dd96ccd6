"""Helpers for tests of bags: small bags made by hand, and the metadata.yaml check of what
`ros2 bag info` reads (the fields rosbag2 Jazzy decodes, version 9)."""

import json
import os
import struct
import sys
from pathlib import Path

import yaml

from eha_sim.bags.io import BagWriter, read_raw


def clock_cdr(ns: int) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<iI", ns // 10**9, ns % 10**9)


def clock_bag(path, n: int, step_ns: int = 10**6, storage: str = "mcap"):
    """A bag of n /clock messages, step_ns apart from 0 (stamp = time)."""
    w = BagWriter(path, storage)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for k in range(n):
        w.write("/clock", k * step_ns, clock_cdr(k * step_ns))
    w.close()
    return path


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


def copy_bag(src: Path, dest: Path, keep) -> Path:
    """A copy of the bag `src` with the messages for which keep(topic, t_ns) is true."""
    w = BagWriter(dest)
    for topic, msgtype, t_ns, data in read_raw(src):
        if topic not in w.counts:
            w.add_topic(topic, msgtype)
        if keep(topic, t_ns):
            w.write(topic, t_ns, data)
    w.close()
    return dest


def noisy_copy(src: Path, dest: Path, noise: dict[str, float], seed: int = 0) -> Path:
    """A copy of the bag `src` with white noise of these standard deviations added to the
    piston position and velocity and the motor speed (/eha/joint_states) and to the chamber
    pressures: measured signals, as a real actuator's bag has them."""
    import numpy as np

    from eha_sim.bags.io import TYPESTORE

    rng = np.random.default_rng(seed)
    pressures = {"/eha/chamber1_pressure": "p1", "/eha/chamber2_pressure": "p2"}
    w = BagWriter(dest)
    for topic, msgtype, t_ns, data in read_raw(src):
        if topic not in w.counts:
            w.add_topic(topic, msgtype)
        if topic == "/eha/joint_states" or topic in pressures:
            msg = TYPESTORE.deserialize_cdr(data, msgtype)
            if topic in pressures:
                msg.fluid_pressure += rng.normal(0.0, noise[pressures[topic]])
            else:  # (the decoded arrays are views of the read-only buffer)
                msg.position, msg.velocity = msg.position.copy(), msg.velocity.copy()
                msg.position[0] += rng.normal(0.0, noise["position"])
                msg.velocity[0] += rng.normal(0.0, noise["velocity"])
                msg.velocity[1] += rng.normal(0.0, noise["motor_speed"])
            data = TYPESTORE.serialize_cdr(msg, msgtype)
        w.write(topic, t_ns, data)
    w.close()
    return dest
