"""sensor_msgs/msg/JointState from CDR bytes to arrays, without rclpy: the fast path analysis reads with."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError

JOINT_STATE = "sensor_msgs/msg/JointState"


class JointStates(NamedTuple):
    """A JointState topic as arrays: row i is message i, column j is joint ``names[j]``.

    ``position``/``velocity``/``effort`` are NaN where a message left that array empty.
    """

    stamps_s: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class _Layout(NamedTuple):
    sec: int
    nanosec: int
    names: list[str]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (byte offset, length) x3
    #: byte positions that must equal the first message's for the same layout (no stamp,
    #: no doubles, no padding)
    fixed: np.ndarray


def _parse_joint_state(buf: bytes) -> tuple[_Layout, np.ndarray, np.ndarray, np.ndarray]:
    """Parse one JointState CDR message (either byte order) the slow, careful way."""
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        raise ValueError("not a CDR message (bad encapsulation header)")
    end = "<" if buf[1] == 1 else ">"
    fixed: list[range] = [range(2)]
    pos = 4

    def align(n: int) -> None:
        nonlocal pos
        pos += (-(pos - 4)) % n

    def u32() -> int:
        nonlocal pos
        align(4)
        fixed.append(range(pos, pos + 4))
        (v,) = struct.unpack_from(end + "I", buf, pos)
        pos += 4
        return v

    def string() -> str:
        nonlocal pos
        n = u32()
        if n == 0 or pos + n > len(buf):
            raise ValueError("bad string length")
        fixed.append(range(pos, pos + n))
        s = bytes(buf[pos:pos + n - 1]).decode()
        pos += n
        return s

    sec, nanosec = struct.unpack_from(end + "iI", buf, pos)
    pos += 8
    string()  # frame_id
    names = [string() for _ in range(u32())]
    arrays = []
    values = []
    for _ in range(3):
        count = u32()
        if count:
            align(8)
        if pos + 8 * count > len(buf):
            raise ValueError("array runs past the end of the message")
        arrays.append((pos, count))
        values.append(np.frombuffer(buf, dtype=end + "f8", count=count, offset=pos).astype(np.float64))
        pos += 8 * count
    fixed_idx = np.fromiter((i for r in fixed for i in r), dtype=np.int64)
    layout = _Layout(sec, nanosec, names, tuple(arrays), fixed_idx)
    return layout, values[0], values[1], values[2]


def decode_joint_states(raws: Sequence[bytes], *, source: str = "message") -> JointStates:
    """Decode many sensor_msgs/msg/JointState CDR messages into arrays (see :class:`JointStates`).

    Fast path: messages are grouped by length; within a group, those with the group's first
    message's byte layout (names, frame_id, array sizes; little-endian) are decoded together
    with numpy. Any other message is parsed on its own. Names must not change (ConfigError).
    """
    n = len(raws)
    if n == 0:
        empty = np.zeros((0, 0))
        return JointStates(np.zeros(0), [], empty, empty.copy(), empty.copy())

    def parse(i: int):
        try:
            return _parse_joint_state(raws[i])
        except (ValueError, struct.error) as exc:
            raise ConfigError(f"message {i} is not a JointState: {exc}", source=source) from None

    names = parse(0)[0].names
    k = len(names)
    stamps = np.empty(n, dtype=np.float64)
    out = [np.full((n, k), np.nan) for _ in range(3)]
    done = np.zeros(n, dtype=bool)

    def check(i: int, layout: _Layout) -> None:
        if layout.names != names:
            raise ConfigError(f"joint names change at message {i}: {layout.names} after {names}", source=source)
        for j, (_offset, count) in enumerate(layout.arrays):
            if count not in (0, k):
                raise ConfigError(f"message {i}: {('position', 'velocity', 'effort')[j]} has {count} "
                                  f"values for {k} joints", source=source)

    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    unique, first_of = np.unique(lengths, return_index=True)
    for length, first in zip(unique.tolist(), first_of.tolist()):
        layout, *_ = parse(first)
        check(first, layout)
        if raws[first][1] != 1:  # big-endian: the slow path below
            continue
        rows = np.flatnonzero(lengths == length)
        block = np.frombuffer(b"".join([raws[i] for i in rows]), dtype=np.uint8).reshape(rows.size, length)
        template = block[rows.searchsorted(first)]
        match = (block[:, layout.fixed] == template[layout.fixed]).all(axis=1)
        rows, good = rows[match], block[match]
        sec = np.ascontiguousarray(good[:, 4:8]).view("<i4")[:, 0]
        nsec = np.ascontiguousarray(good[:, 8:12]).view("<u4")[:, 0]
        stamps[rows] = sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9
        for j, (offset, count) in enumerate(layout.arrays):
            if count:
                out[j][rows] = np.ascontiguousarray(good[:, offset:offset + 8 * count]).view("<f8")
        done[rows] = True
    for i in np.flatnonzero(~done).tolist():
        layout, *values = parse(i)
        check(i, layout)
        stamps[i] = layout.sec + layout.nanosec * 1e-9
        for j, vals in enumerate(values):
            if vals.size:
                out[j][i] = vals
    return JointStates(stamps, list(names), out[0], out[1], out[2])
