"""rosbag2 bags of the EHA topics, written and read with rosbags (no ROS needed).

Bags are rosbag2 version 9 with the Jazzy typestore (type hashes and definitions as Jazzy's
`ros2 bag` expects), MCAP by default (the Jazzy default) or sqlite3, and concrete QoS in
metadata.yaml. The MCAP writer streams 1 MiB chunks to disk, so memory stays flat however long
the recording. A finished chunk goes to the OS as it is written, so a killed recorder loses
only the chunk it was filling (`eha recover` makes a readable bag of the rest).
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from eha_sim.errors import BagError

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# What the nodes offer (eha_msgs_py.contract.QOS): reliable, keep last 100, volatile.
OFFERED_QOS = Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE,
                  QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
# Types whose serialized form starts with a time (a std_msgs/Header, or the Clock itself).
STAMPED = {"sensor_msgs/msg/JointState", "sensor_msgs/msg/FluidPressure",
           "geometry_msgs/msg/WrenchStamped", "rosgraph_msgs/msg/Clock",
           "diagnostic_msgs/msg/DiagnosticArray"}



class BagWriter:
    """Write serialized messages of named topics into a new bag at `path`."""

    def __init__(self, path: Path | str, storage: str = "mcap", compress: bool = False) -> None:
        """compress: zstd-compressed MCAP chunks (or sqlite3 messages)."""
        if storage not in STORAGES:
            raise BagError(f"storage={storage!r}: must be one of {sorted(STORAGES)}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; a bag is never overwritten")
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        if compress:
            mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
            self._writer.set_compression(mode, CompressionFormat.ZSTD)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str) -> None:
        """msgtype as `pkg/msg/Name`."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[OFFERED_QOS])
        self.counts[topic] = 0

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(self._connections[topic], t_ns, data)
        self.counts[topic] += 1

    def set_custom_data(self, key: str, value: str) -> None:
        """A key of metadata.yaml's custom_data (written when the bag is closed)."""
        self._writer.set_custom_data(key, value)

    def sync(self) -> None:
        """Ask the OS to put what is written of the MCAP file on the disk (fsync)."""
        for f in self.path.glob("*.mcap"):
            fd = os.open(f, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    def abort(self) -> None:
        """Stop without finishing the file (after a write failed): what is on disk stays, as
        a killed recorder leaves it (`eha recover` reads it)."""
        if self._writer is not None:
            with contextlib.suppress(OSError):  # the buffered tail may not fit either
                self._writer.abort()
            self._writer = None

    def close(self) -> None:
        """Finish the file and write metadata.yaml (a bag is readable only after this)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _unreadable(path: Path | str, exc: Exception) -> BagError:
    """The error of a bag that cannot be read, with what to do: a cut-off MCAP recording (no
    metadata.yaml, or a file that ends early) is for `eha recover`, which also takes the file."""
    path = Path(path)
    recover = f"`eha recover {path}` writes its complete chunks into a new bag"
    hint = ""
    if path.is_file() and path.suffix == ".mcap":
        hint = (f"; a rosbag2 bag is its folder ({path.parent}); if the recording was cut off, "
                + recover)
    elif path.is_dir() and any(path.glob("*.mcap")):
        hint = ("; it has no metadata.yaml: the recording was cut off (a killed recorder?), "
                if not (path / "metadata.yaml").exists() else
                "; if its MCAP file was cut off (a killed recorder, a full disk), ") + recover
    return BagError(f"{path}: not a readable rosbag2 bag ({type(exc).__name__}: {exc}){hint}")


def read_raw(path: Path | str, topics=None, start: int | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, timestamp ns, serialized data) in time order, of `topics` (default:
    all), from timestamp `start` on, streamed from disk; BagError if unreadable."""
    try:
        with Reader(Path(path)) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            if not conns:  # (rosbags reads an empty selection as "all")
                return
            for conn, t_ns, data in reader.messages(connections=conns, start=start):
                yield conn.topic, conn.msgtype, t_ns, data
    except Exception as exc:  # rosbags raises several types for a broken bag
        raise _unreadable(path, exc) from None


def bag_index(path: Path | str) -> tuple[dict[str, tuple[str, int]], int]:
    """{topic: (msgtype, message count)} and the first timestamp (ns) of a bag, from its
    index; BagError if unreadable."""
    try:
        with Reader(Path(path)) as reader:
            out: dict[str, tuple[str, int]] = {}
            for conn in reader.connections:
                out[conn.topic] = (conn.msgtype, out.get(conn.topic, ("", 0))[1] + conn.msgcount)
            return out, reader.start_time
    except Exception as exc:  # rosbags raises several types for a broken bag
        raise _unreadable(path, exc) from None


def merge_bags(sources: dict[str, Path], dest: Path, compress: bool = True) -> dict[str, int]:
    """One bag with the topics of each source bag under its prefix (`/run/eha/...`)."""
    out = BagWriter(dest, compress=compress)
    try:
        for prefix, src in sources.items():
            for topic, msgtype, t_ns, data in read_raw(src):
                name = f"{prefix}{topic}"
                if name not in out.counts:
                    out.add_topic(name, msgtype)
                out.write(name, t_ns, data)
    finally:
        out.close()
    return out.counts


def _custom(path: Path | str) -> dict[str, str]:
    """The custom_data of a bag's metadata.yaml ({} for a bag without it)."""
    import yaml

    try:
        meta = yaml.safe_load((Path(path) / "metadata.yaml").read_text())
        return meta["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return {}


def recorded_losses(path: Path | str) -> list[tuple[str, int, int, int]]:
    """The losses the recorder wrote into metadata.yaml's custom_data: (topic, messages
    missed, stamp before, stamp after in ns) per gap, and (topic, missed, 0, 0) for what a
    full queue dropped or was not placed in time; [] for a bag without that record."""
    import json

    custom = _custom(path)
    try:
        lost = json.loads(custom.get("eha.lost_messages", "{}"))
        spans = [tuple(g) for g in json.loads(custom.get("eha.lost_spans", "[]"))]
    except (TypeError, ValueError):
        return []
    in_spans = {t: 0 for t in lost}
    for topic, n, _, _ in spans:
        in_spans[topic] = in_spans.get(topic, 0) + n
    return spans + [(t, n - in_spans[t], 0, 0) for t, n in lost.items() if n > in_spans[t]]


def check_recorded(path: Path | str) -> None:
    """BagError naming the topics and time spans the recorder said it lost, or the topics it
    said were cut off at the end (nothing more delivered: what was lost is not known)."""
    import json

    cut = json.loads(_custom(path).get("eha.cut_off", "[]") or "[]")
    if cut:
        raise BagError(f"{path}: the recorder got nothing more of {', '.join(cut)} for its last "
                       "seconds while their publisher was there: the recording may end short of "
                       "what was sent, by a count not known")
    losses = recorded_losses(path)
    if losses:
        raise BagError(f"{path}: a recording with gaps (the recorder lost messages): " + "; ".join(
            f"{t} {n} messages" + (f" between {a * 1e-9:.3f} s and {b * 1e-9:.3f} s" if b else "")
            for t, n, a, b in losses))


def check_grid(path: Path | str, topic: str, stamps: list[int], period_ns: int,
               silent=None) -> None:
    """BagError if the sorted stamps of a topic with one message a tick skip a tick (but for
    the ticks `silent(t_ns)` says the plant did not send)."""
    for a, b in itertools.pairwise(stamps):
        if b - a > 1.5 * period_ns and not (silent is not None and all(
                silent(t) for t in range(a + period_ns, b - period_ns // 2, period_ns))):
            raise BagError(f"{path}: {topic} has a gap from {a * 1e-9:.3f} s to {b * 1e-9:.3f} s "
                           f"({round((b - a) / period_ns) - 1} ticks missing)")


def read_messages(path: Path | str, topics=None) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp ns, deserialized message) in time order; BagError if unreadable."""
    for topic, msgtype, t_ns, data in read_raw(path, topics):
        try:
            msg = TYPESTORE.deserialize_cdr(data, msgtype)
        except Exception as exc:  # a damaged message: say which
            raise BagError(f"{path}: the {msgtype} on {topic} at {t_ns} ns does not decode "
                           f"({type(exc).__name__}: {exc})") from None
        yield topic, t_ns, msg
