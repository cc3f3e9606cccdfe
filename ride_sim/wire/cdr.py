"""JointState, JointTrajectory blocks and Clock as exact CDR bytes, both ways, without rclpy.

The messages are sensor_msgs/JointState, trajectory_msgs/JointTrajectory (blocks of steps) and
rosgraph_msgs/Clock. Every message of a lockstep step between the plant, controller and road
goes through here: :class:`JointStateEncoder` serialises the names once and per message writes
only the stamp and the arrays (rclpy publishes ``bytes`` as they are), and
:class:`JointStateDecoder` reads messages of a layout it has seen with ``np.frombuffer``,
anything else with the careful parser :func:`parse_joint_state` (which the bag reader uses
too). The messages on the wire are the same standard messages.

Format: XCDR1 little-endian (encapsulation 00 01 00 00), alignment relative to the byte after
the 4-byte encapsulation header, strings as uint32 length (with the terminating NUL) + bytes +
NUL, sequences as uint32 count + elements, float64 elements aligned to 8, no trailing padding:
byte for byte what rosbags serialises (bench/lockstep.py checks it), which rclpy, rosbags and
the mcap library read (test/integration/test_cosim.py reads the bags all three ways). Why raw
bytes, and what they save: bench/DESIGN_NOTES.md, "Raw CDR in the nodes" and "ride_sim.wire.cdr:
block encoding and decoding by index".
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np

_HEADER = b"\x00\x01\x00\x00"
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_EMPTY = np.zeros(0)


def _string(text: str, pos: int) -> tuple[bytes, int]:
    """A CDR string at payload offset ``pos`` (aligned to 4 first)."""
    data = text.encode() + b"\x00"
    pad = (-pos) % 4
    out = b"\x00" * pad + _U32.pack(len(data)) + data
    return out, pos + len(out)


def _header_and_names(frame_id: str, names: Sequence[str]) -> tuple[bytes, int]:
    """The constant part after the stamp of a message starting with a Header and a string sequence.

    The sequence is JointState's ``name`` or JointTrajectory's ``joint_names``.

    Returns:
        (the bytes, the payload offset after them).
    """
    pos = 8  # after the stamp (payload offsets)
    body, pos = _string(frame_id, pos)
    pad = (-pos) % 4
    body += b"\x00" * pad + _U32.pack(len(names))
    pos += pad + 4
    for name in names:
        s, pos = _string(name, pos)
        body += s
    return body, pos


class JointStateEncoder:
    """JointState CDR bytes for fixed names.

    ``fields`` says which of position, velocity and effort are filled.
    """

    def __init__(
        self, names: Sequence[str], fields: Sequence[str] = ("position",), frame_id: str = ""
    ):
        unknown = set(fields) - {"position", "velocity", "effort"}
        if unknown:
            raise ValueError(f"unknown JointState fields {sorted(unknown)}")
        self.names = list(names)
        self.frame_id = frame_id
        self.fields = tuple(f for f in ("position", "velocity", "effort") if f in fields)
        n = len(self.names)
        body, pos = _header_and_names(frame_id, self.names)
        # constant pieces between the arrays: [count (+ padding to 8)] for each of the three
        self._pieces: list[bytes] = []
        self._sizes: list[int] = []
        piece = body
        for f in ("position", "velocity", "effort"):
            count = n if f in self.fields else 0
            pad = (-pos) % 4
            piece += b"\x00" * pad + _U32.pack(count)
            pos += pad + 4
            if count:
                pad = (-pos) % 8
                piece += b"\x00" * pad
                pos += pad
                self._pieces.append(piece)
                self._sizes.append(count)
                piece = b""
                pos += 8 * count
        self._tail = piece
        self.size = 4 + pos

    def encode(self, stamp_ns: int, *arrays: np.ndarray) -> bytes:
        """The message with stamp ``stamp_ns`` and one float64 array per field, ``fields`` order."""
        if len(arrays) != len(self.fields):
            raise ValueError(f"{len(arrays)} arrays for fields {self.fields}")
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        parts = [_HEADER, _STAMP.pack(sec, nsec)]
        for piece, size, values in zip(self._pieces, self._sizes, arrays):
            data = np.ascontiguousarray(values, dtype="<f8")
            if data.size != size:
                raise ValueError(f"{data.size} values for {size} names")
            parts.append(piece)
            parts.append(data.tobytes())
        parts.append(self._tail)
        return b"".join(parts)


def clock_cdr(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock with ``clock`` = stamp_ns."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _HEADER + _STAMP.pack(sec, nsec)


def clock_stamp_ns(raw: bytes) -> int:
    """The stamp of a rosgraph_msgs/Clock CDR message (either byte order)."""
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError("not a Clock CDR message")
    sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return sec * 1_000_000_000 + nsec


class Decoded(NamedTuple):
    """One decoded JointState.

    Attributes:
        stamp_ns: the header stamp, ns.
        names: the joint names.
        position: shape (len(names),) or (0,), read-only.
        velocity: shape (len(names),) or (0,), read-only.
        effort: shape (len(names),) or (0,), read-only.
        frame_id: the header's frame_id (ride_sim: the run's token).
    """

    stamp_ns: int
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    frame_id: str = ""


class _Known(NamedTuple):
    #: (start, end, bytes): every byte but the stamp's and the arrays' values, in runs (header,
    #: frame_id, names, counts, padding), which a message of this layout repeats exactly
    runs: tuple[tuple[int, int, bytes], ...]
    arrays: tuple[tuple[int, int], ...]  # (offset, count)
    names: list[str]
    frame_id: str


def header_frame_id(raw: bytes) -> str:
    """``header.frame_id`` of a CDR message starting with a std_msgs/Header (either byte order)."""
    if len(raw) < 16 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError("not a CDR message with a header")
    (length,) = struct.unpack_from("<I" if raw[1] == 1 else ">I", raw, 12)
    if length == 0 or 16 + length > len(raw):
        raise ValueError("bad frame_id length")
    return bytes(raw[16 : 16 + length - 1]).decode()


class JointStateDecoder:
    """Read JointState CDR messages, a layout seen before by index.

    A layout seen before (same length, names and counts) is read with three ``np.frombuffer``
    calls, anything else by :func:`parse_joint_state`. The arrays returned are read-only (views of
    the message bytes for a known layout).
    """

    def __init__(self):
        self._known: dict[int, _Known] = {}

    def decode(self, raw: bytes) -> Decoded:
        """Decode one JointState message.

        Raises:
            ValueError: (or struct.error) bytes that are not a JointState.
        """
        known = self._known.get(len(raw))
        if known is not None:
            for start, end, constant in known.runs:
                if raw[start:end] != constant:
                    return self._learn(raw)
            sec, nsec = _STAMP.unpack_from(raw, 4)
            values = [
                np.frombuffer(raw, "<f8", count, offset) if count else _EMPTY
                for offset, count in known.arrays
            ]
            return Decoded(sec * 1_000_000_000 + nsec, known.names, *values, known.frame_id)
        return self._learn(raw)

    def _learn(self, raw: bytes) -> Decoded:
        layout, position, velocity, effort = parse_joint_state(raw)
        for values in (position, velocity, effort):
            values.flags.writeable = False
        frame_id = header_frame_id(raw)
        if raw[1] == 1:
            # the values' bytes: the stamp and the arrays' doubles; every other byte is the layout's
            variable = [(4, 12)] + [
                (offset, offset + 8 * count) for offset, count in layout.arrays if count
            ]
            runs, pos = [], 0
            for start, end in variable:
                if start > pos:
                    runs.append((pos, start, bytes(raw[pos:start])))
                pos = end
            if pos < len(raw):
                runs.append((pos, len(raw), bytes(raw[pos:])))
            self._known[len(raw)] = _Known(tuple(runs), layout.arrays, layout.names, frame_id)
        return Decoded(
            layout.sec * 1_000_000_000 + layout.nanosec,
            layout.names,
            position,
            velocity,
            effort,
            frame_id,
        )


class JointStateLayout(NamedTuple):
    """Where the parts of one JointState message are (see :func:`parse_joint_state`)."""

    sec: int
    nanosec: int
    names: list[str]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (byte offset, length) x3
    #: byte positions that must equal the first message's for the same layout (no stamp,
    #: no doubles, no padding)
    fixed: np.ndarray


def parse_joint_state(buf: bytes) -> tuple[JointStateLayout, np.ndarray, np.ndarray, np.ndarray]:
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
        s = bytes(buf[pos : pos + n - 1]).decode()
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
        values.append(
            np.frombuffer(buf, dtype=end + "f8", count=count, offset=pos).astype(np.float64)
        )
        pos += 8 * count
    fixed_idx = np.fromiter((i for r in fixed for i in r), dtype=np.int64)
    layout = JointStateLayout(sec, nanosec, names, tuple(arrays), fixed_idx)
    return layout, values[0], values[1], values[2]


_DURATION = struct.Struct("<iI")


TRAJECTORY_FIELDS = ("positions", "velocities", "accelerations")


class TrajectoryBlockEncoder:
    """trajectory_msgs/JointTrajectory CDR bytes for a block of samples of fixed joint names.

    ``header.stamp`` = the first sample's sim time, ``joint_names`` = the names, one point per
    sample with the arrays of ``fields`` (any of positions, velocities, accelerations, in that
    order) filled and the others (and effort) empty, ``time_from_start`` = the sample's sim time
    minus the first one's. The road, state and outputs topics are such blocks.
    """

    def __init__(
        self,
        names: Sequence[str],
        fields: Sequence[str] = ("positions", "velocities"),
        frame_id: str = "",
    ):
        unknown = set(fields) - set(TRAJECTORY_FIELDS)
        if unknown:
            raise ValueError(f"unknown JointTrajectoryPoint fields {sorted(unknown)}")
        self.names = list(names)
        self.fields = tuple(f for f in TRAJECTORY_FIELDS if f in fields)
        self.n = len(self.names)
        body, pos = _header_and_names(frame_id, self.names)
        self._prefix = body
        self._prefix_end = pos  # payload offset after the names (the points' count comes next)
        self._layouts: dict[int, _BlockLayout] = {}

    def _layout(self, m: int) -> "_BlockLayout":
        """Where everything of an ``m``-point block goes; made once per block length.

        A template of the message (names, array lengths and padding filled in, values and durations
        zero) and the indices of the values in its payload as float64 and of the durations as int32
        (CDR aligns each float64 array to 8 and each Duration to 4 bytes of the payload, so both are
        whole indices).
        """
        layout = self._layouts.get(m)
        if layout is not None:
            return layout
        n = self.n
        tail = bytearray()
        pos = self._prefix_end
        pad = (-pos) % 4
        tail += b"\x00" * pad + _U32.pack(m)
        pos += pad + 4
        values = {f: np.empty((m, n), dtype=np.intp) for f in self.fields}
        durations = np.empty((m, 2), dtype=np.intp)
        for i in range(m):
            for field in (*TRAJECTORY_FIELDS, "effort"):
                count = n if field in values else 0
                pad = (-pos) % 4
                tail += b"\x00" * pad + _U32.pack(count)
                pos += pad + 4
                if count:
                    pad = (-pos) % 8
                    tail += b"\x00" * pad
                    pos += pad
                    values[field][i] = pos // 8 + np.arange(n)
                    tail += b"\x00" * (8 * n)
                    pos += 8 * n
            pad = (-pos) % 4
            tail += b"\x00" * pad
            pos += pad
            durations[i] = (pos // 4, pos // 4 + 1)
            tail += b"\x00" * 8
            pos += 8
        template = _HEADER + b"\x00" * _STAMP.size + self._prefix + bytes(tail)
        layout = _BlockLayout(template, tuple(values[f] for f in self.fields), durations)
        if len(self._layouts) < 64:  # block lengths are few (the block size and a last one)
            self._layouts[m] = layout
        return layout

    def encode(self, stamp_ns: int, offsets_ns: Sequence[int], *arrays: np.ndarray) -> bytes:
        """Encode one block.

        The bytes are the message's template (:meth:`_layout`) with the values and durations written
        in by index, so a block costs a few numpy calls whatever its length.

        Args:
            stamp_ns: the header stamp, ns (t_k of the first point).
            offsets_ns: each point's time_from_start, ns.
            *arrays: one (samples, names) array per field, in ``fields`` order.

        Returns:
            The CDR message.

        Raises:
            ValueError: the wrong number of arrays, or an array of the wrong shape.
        """
        m = len(offsets_ns)
        if len(arrays) != len(self.fields):
            raise ValueError(f"{len(arrays)} arrays for fields {self.fields}")
        for a in arrays:
            if np.shape(a) != (m, self.n):
                raise ValueError(
                    f"block array of shape {np.shape(a)} for {m} samples of {self.n} names"
                )
        layout = self._layout(m)
        out = bytearray(layout.template)
        payload_f8 = np.frombuffer(out, dtype="<f8", offset=4, count=(len(out) - 4) // 8)
        for index, a in zip(layout.values, arrays):
            payload_f8[index] = a
        offsets = np.asarray(offsets_ns, dtype=np.int64)
        payload_i4 = np.frombuffer(out, dtype="<i4", offset=4, count=(len(out) - 4) // 4)
        payload_i4[layout.durations[:, 0]] = offsets // 1_000_000_000
        payload_i4[layout.durations[:, 1]] = offsets % 1_000_000_000
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        _STAMP.pack_into(out, 4, sec, nsec)
        return bytes(out)


class _BlockLayout(NamedTuple):
    template: bytes
    values: tuple[np.ndarray, ...]  # per field: (points, names) float64 indices into the payload
    durations: np.ndarray  # (points, 2): int32 indices of each point's sec and nanosec


class RoadBlockEncoder(TrajectoryBlockEncoder):
    """The road's blocks: ``positions`` = z (m), ``velocities`` = dz/dt (m/s) per contact."""

    def __init__(self, names: Sequence[str], frame_id: str = ""):
        super().__init__(names, ("positions", "velocities"), frame_id)


class TrajectoryBlock(NamedTuple):
    """One decoded JointTrajectory block.

    Attributes:
        stamp_ns: the header stamp, ns.
        names: the joint names.
        offsets_ns: each point's time_from_start, ns.
        positions: shape (samples, names); None where the points leave the array empty.
        velocities: likewise.
        accelerations: likewise.
    """

    stamp_ns: int
    names: list[str]
    offsets_ns: list[int]
    positions: np.ndarray | None  # (samples, names); None where the points leave the array empty
    velocities: np.ndarray | None
    accelerations: np.ndarray | None


class RoadBlock(NamedTuple):
    """One decoded road block.

    Attributes:
        stamp_ns: the header stamp, ns (t_k of the first sample).
        names: the contacts, in model order.
        offsets_ns: each sample's time_from_start, ns.
        z: shape (samples, contacts), road elevation in m (up).
        vz: shape (samples, contacts), dz/dt in m/s.
    """

    stamp_ns: int
    names: list[str]
    offsets_ns: list[int]
    z: np.ndarray  # (samples, contacts)
    vz: np.ndarray


def decode_trajectory_block(raw: bytes) -> TrajectoryBlock:
    """Read a trajectory_msgs/JointTrajectory CDR message (little or big endian).

    Effort is read past, never kept.

    Raises:
        ValueError: (or struct.error) bytes that are not one, or whose points do not all fill the
            same arrays with one value per joint name.
    """
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError("not a CDR message")
    end = "<" if raw[1] == 1 else ">"
    u32 = struct.Struct(end + "I")
    size = len(raw)

    def align(pos: int, n: int) -> int:
        return pos + (-(pos - 4)) % n

    def count(pos: int) -> tuple[int, int]:
        pos = align(pos, 4)
        if pos + 4 > size:
            raise ValueError("truncated")
        return u32.unpack_from(raw, pos)[0], pos + 4

    def string(pos: int) -> tuple[str, int]:
        length, pos = count(pos)
        if length < 1 or pos + length > size:
            raise ValueError("bad string")
        return bytes(raw[pos : pos + length - 1]).decode(), pos + length

    sec, nsec = struct.unpack_from(end + "iI", raw, 4)
    _, pos = string(12)
    n_names, pos = count(pos)
    if n_names > size:
        raise ValueError("bad name count")
    names = []
    for _ in range(n_names):
        name, pos = string(pos)
        names.append(name)
    m, pos = count(pos)
    if m > size:
        raise ValueError("bad point count")
    out: list[np.ndarray | None] = [None, None, None]
    filled: list[bool] | None = None
    offsets = []
    for i in range(m):
        this = []
        for j in range(4):  # positions, velocities, accelerations, effort
            k, pos = count(pos)
            if k:
                pos = align(pos, 8)
                if pos + 8 * k > size:
                    raise ValueError("truncated array")
            if j < 3:
                this.append(bool(k))
                if k:
                    if k != n_names:
                        raise ValueError(f"point {i}: {k} values for {n_names} joint names")
                    if out[j] is None:
                        out[j] = np.empty((m, n_names))
                    out[j][i] = np.frombuffer(raw, end + "f8", k, pos)
            pos += 8 * k
        if filled is None:
            filled = this
        elif this != filled:
            raise ValueError(f"point {i} fills other arrays than point 0")
        pos = align(pos, 4)
        if pos + 8 > size:
            raise ValueError("truncated time_from_start")
        d_sec, d_nsec = struct.unpack_from(end + "iI", raw, pos)
        pos += 8
        offsets.append(d_sec * 1_000_000_000 + d_nsec)
    return TrajectoryBlock(sec * 1_000_000_000 + nsec, names, offsets, *out)


class _KnownBlock(NamedTuple):
    mask: np.ndarray  # the structural bytes: everything but the stamp, the values and the durations
    structure: np.ndarray  # their values
    names: list[str]
    # per field of TRAJECTORY_FIELDS: float64 indices, or None
    values: tuple[np.ndarray | None, ...]
    durations: np.ndarray  # (points, 2): int32 indices of sec and nanosec


class TrajectoryBlockDecoder:
    """:func:`decode_trajectory_block` with a memory of layouts, for blocks that all look alike.

    That is the road's stream to the plant. A message whose every byte outside its stamp, values and
    durations equals that of a message read before (the same length, frame_id, names, point count
    and filled arrays) is read by index: a few numpy calls instead of a Python loop per point.
    Anything else goes through :func:`decode_trajectory_block`, which raises ValueError for bytes
    that are not a JointTrajectory. A layout is remembered only when :class:`TrajectoryBlockEncoder`
    gives exactly the message's bytes for what was decoded, so both paths return the same block.

    Args:
        max_layouts: layouts remembered at most.
    """

    def __init__(self, max_layouts: int = 16):
        self._known: dict[int, _KnownBlock] = {}
        self.max_layouts = max_layouts

    def decode(self, raw: bytes) -> TrajectoryBlock:
        """Decode one block, by index when its layout is known.

        Raises:
            ValueError: (or struct.error) bytes that are not a JointTrajectory block.
        """
        known = self._known.get(len(raw))
        if known is not None:
            buf = np.frombuffer(raw, dtype=np.uint8)
            if np.array_equal(buf[known.mask], known.structure):
                f8 = np.frombuffer(raw, dtype="<f8", offset=4, count=(len(raw) - 4) // 8)
                u4 = np.frombuffer(raw, dtype="<u4", offset=4, count=(len(raw) - 4) // 4)
                sec, nsec = _STAMP.unpack_from(raw, 4)
                d_sec = u4[known.durations[:, 0]].astype(np.int64)
                d_sec = np.where(d_sec >= 2**31, d_sec - 2**32, d_sec)  # the int32 seconds
                offsets = (d_sec * 1_000_000_000 + u4[known.durations[:, 1]]).tolist()
                arrays = [None if index is None else f8[index] for index in known.values]
                return TrajectoryBlock(sec * 1_000_000_000 + nsec, known.names, offsets, *arrays)
        block = decode_trajectory_block(raw)
        if known is None and len(self._known) < self.max_layouts:
            self._learn(raw, block)
        return block

    def _learn(self, raw: bytes, block: TrajectoryBlock) -> None:
        if raw[1] != 1 or not block.offsets_ns:
            return
        present = [
            (f, a)
            for f, a in zip(
                TRAJECTORY_FIELDS, (block.positions, block.velocities, block.accelerations)
            )
            if a is not None
        ]
        try:
            encoder = TrajectoryBlockEncoder(
                block.names, [f for f, _ in present], frame_id=header_frame_id(raw)
            )
        except ValueError:
            return
        if encoder.encode(block.stamp_ns, block.offsets_ns, *(a for _, a in present)) != bytes(raw):
            return  # another serialiser's padding, effort values, ...: always the careful path
        layout = encoder._layout(len(block.offsets_ns))
        mask = np.ones(len(raw), dtype=bool)
        mask[4 : 4 + _STAMP.size] = False
        for index in layout.values:
            for start in 4 + 8 * index.reshape(-1):
                mask[start : start + 8] = False
        for start in 4 + 4 * layout.durations.reshape(-1):
            mask[start : start + 4] = False
        by_field = dict(zip([f for f, _ in present], layout.values))
        self._known[len(raw)] = _KnownBlock(
            mask,
            np.frombuffer(raw, dtype=np.uint8)[mask].copy(),
            list(block.names),
            tuple(by_field.get(f) for f in TRAJECTORY_FIELDS),
            layout.durations,
        )


def decode_road_block(raw: bytes, decoder: TrajectoryBlockDecoder | None = None) -> RoadBlock:
    """Decode a road block: points with one position and one velocity per joint name.

    Args:
        raw: the CDR message.
        decoder: a layout-remembering decoder for the stream (None: decode from scratch).

    Raises:
        ValueError: not such a block.
    """
    block = decode_trajectory_block(raw) if decoder is None else decoder.decode(raw)
    m, n = len(block.offsets_ns), len(block.names)
    z, vz = block.positions, block.velocities
    if m and n and (z is None or vz is None):
        raise ValueError("road points need positions and velocities")
    empty = np.empty((0, n))
    return RoadBlock(
        block.stamp_ns,
        block.names,
        block.offsets_ns,
        empty if z is None else z,
        empty if vz is None else vz,
    )
