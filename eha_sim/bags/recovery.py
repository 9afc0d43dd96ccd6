"""Recover a bag whose recorder was killed: the complete chunks of its MCAP file, as a new bag.

A recorder killed with SIGKILL leaves an MCAP file without its summary and footer, and no
metadata.yaml: no rosbag2 reader opens it. Every chunk it finished is in the file (only the
one being filled is lost). `recover` reads the file record by record, streaming, up to the
first incomplete one and writes the messages of the complete chunks into a new bag; the
original stays as it was.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from rosbags.rosbag2.storage_mcap import decompress  # the chunk codecs rosbags reads with

from eha_sim.bags.io import BagWriter
from eha_sim.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


def _string(buf: bytes, at: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, at)
    return buf[at + 4:at + 4 + n].decode(), at + 4 + n


def _records(buf: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each record in a decompressed chunk."""
    at = 0
    while at + 9 <= len(buf):
        op, n = struct.unpack_from("<BQ", buf, at)
        yield op, buf[at + 9:at + 9 + n]
        at += 9 + n


def _file_records(f: BinaryIO) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each complete record after the magic; stops at a torn one."""
    while len(head := f.read(9)) == 9:
        op, n = struct.unpack("<BQ", head)
        body = f.read(n)
        if len(body) < n:
            return
        yield op, body


def mcap_file(path: Path) -> Path:
    """The .mcap file of a bag folder (or the file itself)."""
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{path}: expected one .mcap file to recover, found {len(files)}")
    return files[0]


class CutMcap:
    """The complete records of a cut-off MCAP file, read as a stream: `messages()` yields
    (topic, msgtype, log time ns, data); afterwards `torn` is the number of bytes after the
    last complete record (0 if the data section ended properly)."""

    def __init__(self, path: Path | str) -> None:
        self.file = mcap_file(Path(path))
        self.torn: int | None = None

    def messages(self) -> Iterator[tuple[str, str, int, bytes]]:
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        with open(self.file, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise BagError(f"{self.file}: not an MCAP file (no MCAP magic at its start)")
            done = len(MAGIC)
            for op, body in _file_records(f):
                if op == OP_DATA_END:
                    self.torn = 0
                    return
                inner = [(op, body)]
                if op == OP_CHUNK:
                    _, _, size, crc = struct.unpack_from("<QQQI", body)
                    compression, at = _string(body, 28)
                    (n,) = struct.unpack_from("<Q", body, at)
                    try:
                        data = decompress(body[at + 8:at + 8 + n], compression, size, crc)
                    except Exception as exc:  # a chunk that does not decode: damaged there
                        raise BagError(f"{self.file}: chunk at byte {done} does not decode "
                                       f"({exc})") from None
                    inner = _records(data)
                for iop, ibody in inner:
                    if iop == OP_SCHEMA:
                        (sid,) = struct.unpack_from("<H", ibody)
                        schemas[sid] = _string(ibody, 2)[0]
                    elif iop == OP_CHANNEL:
                        cid, sid = struct.unpack_from("<HH", ibody)
                        channels[cid] = (_string(ibody, 4)[0], schemas.get(sid, ""))
                    elif iop == OP_MESSAGE:
                        cid, _, log_time = struct.unpack_from("<HIQ", ibody)
                        yield *channels[cid], log_time, ibody[22:]
                done += 9 + len(body)
            self.torn = self.file.stat().st_size - done


def recover(src: Path | str, dest: Path | str | None = None) -> tuple[Path, dict[str, int], int]:
    """Write the recoverable messages of bag `src` into the new bag `dest` (default:
    `<bag folder>_recovered` beside it); returns its path, the message count per topic and the
    bytes of the torn last record that were dropped."""
    cut = CutMcap(src)
    folder = cut.file.parent if Path(src).is_file() else Path(src)
    dest = Path(dest) if dest else folder.with_name(f"{folder.name}_recovered")
    out = None
    try:
        for topic, msgtype, t_ns, data in cut.messages():
            if out is None:
                out = BagWriter(dest)
            if topic not in out.counts:
                out.add_topic(topic, msgtype)
            out.write(topic, t_ns, data)
    finally:
        if out is not None:
            out.close()
    if out is None:
        raise BagError(f"{src}: no complete chunk to recover")
    return dest, out.counts, cut.torn
