"""The serialized form (CDR, little endian, as rmw_fastrtps writes it) of the contract's
per-tick messages, written and read without rclpy's message objects.

The lockstep loop is bound by what each tick costs in Python: building a JointState and
letting rclpy convert it costs about twice what publishing its bytes does (measured: 34 vs
16 us), and a node that takes a message as bytes skips the conversion to an object. Layouts
are those of sensor_msgs/JointState, sensor_msgs/FluidPressure, std_msgs/Float64 and
rosgraph_msgs/Clock; tests/nodes/test_cdr.py checks them against rclpy.serialization both ways.
"""

from __future__ import annotations

import struct
from functools import lru_cache

from eha_sim.errors import CdrError

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_U32 = struct.Struct("<I")


_STAMP = struct.Struct("<iI")


@lru_cache(maxsize=64)
def _joint_state_layout(frame_id: str, names: tuple[str, ...], lengths: tuple[int, int, int]):
    """The struct of a JointState with these names and array lengths: its fields are the
    stamp (sec, nanosec), then the position, velocity and effort values."""
    fmt, off, consts = ["<4siI"], 8, []

    def pad(n: int) -> None:
        nonlocal off
        if (-off) % n:
            fmt.append(f"{(-off) % n}x")
            off += (-off) % n

    def string(s: str) -> None:
        nonlocal off
        b = s.encode() + b"\0"
        pad(4)
        fmt.append(f"I{len(b)}s")
        consts.extend((len(b), b))
        off += 4 + len(b)

    string(frame_id)
    pad(4)
    fmt.append("I")
    consts.append(len(names))
    off += 4
    for name in names:
        string(name)
    for n in lengths:
        pad(4)
        fmt.append("I")
        consts.append(n)
        off += 4
        if n:
            pad(8)
            fmt.append(f"{n}d")
            off += 8 * n
    return struct.Struct("".join(fmt)), tuple(consts)


def joint_state(stamp_ns: int, position, velocity, effort, names, frame_id: str) -> bytes:
    """A serialized sensor_msgs/JointState."""
    layout, consts = _joint_state_layout(frame_id, tuple(names),
                                         (len(position), len(velocity), len(effort)))
    # the constant fields (frame_id, names, lengths) sit between the stamp and each array
    values, i = [ENCAPSULATION, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000], 0
    values.extend(consts[: 2 + 1 + 2 * len(names)])
    i = 3 + 2 * len(names)
    for arr in (position, velocity, effort):
        values.append(consts[i])
        i += 1
        values.extend(arr)
    return layout.pack(*values)


_FLOAT64 = struct.Struct("<4sd")
_CLOCK = struct.Struct("<4siI")


@lru_cache(maxsize=8)
def _pressure_layout(frame_id: str) -> tuple[struct.Struct, bytes]:
    b = frame_id.encode() + b"\0"
    return struct.Struct(f"<4siII{len(b)}s{(-(12 + len(b))) % 8}xdd"), b


def fluid_pressure(stamp_ns: int, pressure: float, frame_id: str, variance: float = 0.0) -> bytes:
    """A serialized sensor_msgs/FluidPressure (Pa)."""
    layout, frame = _pressure_layout(frame_id)
    return layout.pack(ENCAPSULATION, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000,
                       len(frame), frame, pressure, variance)


def float64(value: float) -> bytes:
    """A serialized std_msgs/Float64."""
    return _FLOAT64.pack(ENCAPSULATION, value)


def clock(stamp_ns: int) -> bytes:
    """A serialized rosgraph_msgs/Clock."""
    return _CLOCK.pack(ENCAPSULATION, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def stamp_ns(data) -> int:
    """The header stamp (ns) of a serialized stamped message."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def read_joint_state(data) -> tuple[int, list[str], tuple, tuple, tuple]:
    """(stamp ns, names, position, velocity, effort) of a serialized JointState."""
    try:
        off = 16 + _U32.unpack_from(data, 12)[0]  # past the frame_id
        names = []

        def u32() -> int:
            nonlocal off
            off += (-(off - 4)) % 4
            (n,) = _U32.unpack_from(data, off)
            off += 4
            return n

        for _ in range(u32()):
            n = u32()
            names.append(bytes(data[off:off + n - 1]).decode())
            off += n
        arrays = []
        for _ in range(3):
            n = u32()
            if n:
                off += (-(off - 4)) % 8
            arrays.append(struct.unpack_from(f"<{n}d", data, off))
            off += 8 * n
        return (stamp_ns(data), names, *arrays)
    except (struct.error, UnicodeDecodeError, IndexError) as exc:
        raise CdrError(f"not a JointState ({exc})") from None
