"""Recover a bag whose recorder was killed: the complete chunks of its MCAP file, as a new bag.

A recorder killed with SIGKILL (or a machine that lost power) leaves an MCAP file without its
summary and footer, and no metadata.yaml: no rosbag2 reader opens it. The recorder flushes
every finished chunk (1 MiB) to disk, so the file holds every chunk but the one that was
being filled. `recover` reads the file record by record up to the first incomplete one and
writes the messages of the complete chunks into a new bag; the original stays as it was.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

from rosbags.rosbag2.storage_mcap import decompress  # the chunk codecs rosbags reads with

from .bag import BagError, BagWriter

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


def _string(buf: bytes, at: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, at)
    return buf[at + 4:at + 4 + n].decode(), at + 4 + n


def _records(buf: bytes, at: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each complete record in buf[at:end]; stops at a torn one."""
    while at + 9 <= end:
        op, n = struct.unpack_from("<BQ", buf, at)
        if at + 9 + n > end:
            return
        yield op, buf[at + 9:at + 9 + n]
        at += 9 + n


def _mcap_file(path: Path) -> Path:
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{path}: expected one .mcap file to recover, found {len(files)}")
    return files[0]


def scan(path: Path | str) -> tuple[dict[int, tuple[str, str]], list[tuple[int, int, bytes]], int]:
    """The channels {id: (topic, msgtype)}, the messages (channel, log time ns, data) of the
    complete records, and the number of bytes after them (the torn tail)."""
    f = _mcap_file(Path(path))
    buf = f.read_bytes()
    if not buf.startswith(MAGIC):
        raise BagError(f"{f}: not an MCAP file (no MCAP magic at its start)")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    done = len(MAGIC)

    def take(op: int, body: bytes) -> None:
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body)
            schemas[sid] = _string(body, 2)[0]
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body)
            channels[cid] = (_string(body, 4)[0], schemas.get(sid, ""))
        elif op == OP_MESSAGE:
            cid, _, log_time = struct.unpack_from("<HIQ", body)
            messages.append((cid, log_time, body[22:]))

    for op, body in _records(buf, len(MAGIC), len(buf)):
        if op == OP_DATA_END:
            break
        if op == OP_CHUNK:
            _, _, size, crc = struct.unpack_from("<QQQI", body)
            compression, at = _string(body, 28)
            (n,) = struct.unpack_from("<Q", body, at)
            try:
                inner = decompress(body[at + 8:at + 8 + n], compression, size, crc)
            except Exception as exc:  # a chunk that does not decode: the file is damaged there
                raise BagError(f"{f}: chunk at byte {done} does not decode ({exc})") from None
            for iop, ibody in _records(inner, 0, len(inner)):
                take(iop, ibody)
        else:
            take(op, body)
        done += 9 + len(body)
    return channels, messages, len(buf) - done


def recover(src: Path | str, dest: Path | str | None = None) -> tuple[Path, dict[str, int], int]:
    """Write the recoverable messages of bag `src` into the new bag `dest` (default:
    `<src>_recovered`); returns its path, the message count per topic and the torn bytes."""
    src = Path(src)
    dest = Path(dest) if dest else src.with_name(f"{src.name}_recovered")
    channels, messages, torn = scan(src)
    if not messages:
        raise BagError(f"{src}: no complete chunk to recover ({torn} bytes after the header)")
    out = BagWriter(dest)
    try:
        for cid, t_ns, data in messages:
            topic, msgtype = channels[cid]
            if topic not in out.counts:
                out.add_topic(topic, msgtype)
            out.write(topic, t_ns, data)
    finally:
        out.close()
    return dest, out.counts, torn
