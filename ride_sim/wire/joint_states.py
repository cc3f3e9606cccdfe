"""sensor_msgs/msg/JointState from CDR bytes to arrays, without rclpy (analysis's fast path)."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ride_sim.wire.cdr import JointStateLayout, decode_trajectory_block, parse_joint_state
from ride_sim.core.errors import ConfigError

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
#: what ride_sim reads as named arrays: JointState (a message a row) and JointTrajectory blocks
#: (a point a row: ride_sim's road, state and outputs topics, see ride_sim.wire.blocks)
ARRAY_TYPES = (JOINT_STATE, JOINT_TRAJECTORY)


class JointStates(NamedTuple):
    """A JointState topic as arrays: row i is message i, column j is joint ``names[j]``.

    ``position``/``velocity``/``effort`` are NaN where a message left that array empty.
    """

    stamps_s: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def decode_joint_states(
    raws: Sequence[bytes], *, source: str = "message", first_index: int = 0
) -> JointStates:
    """Decode many sensor_msgs/msg/JointState CDR messages into arrays (see :class:`JointStates`).

    Fast path: messages are grouped by length; within a group, those with the group's first
    message's byte layout (names, frame_id, array sizes; little-endian) are decoded together
    with numpy. Any other message is parsed on its own. Names must not change (ConfigError).
    ``first_index``: the number of ``raws[0]`` in its topic, for the error messages.
    """
    n = len(raws)
    if n == 0:
        empty = np.zeros((0, 0))
        return JointStates(np.zeros(0), [], empty, empty.copy(), empty.copy())

    def parse(i: int):
        try:
            return parse_joint_state(raws[i])
        except (ValueError, struct.error) as exc:
            raise ConfigError(
                f"message {first_index + i} is not a JointState: {exc}", source=source
            ) from None

    names = parse(0)[0].names
    k = len(names)
    stamps = np.empty(n, dtype=np.float64)
    out = [np.full((n, k), np.nan) for _ in range(3)]
    done = np.zeros(n, dtype=bool)

    def check(i: int, layout: JointStateLayout) -> None:
        if layout.names != names:
            raise ConfigError(
                f"joint names change at message {first_index + i}: {layout.names} after {names}",
                source=source,
            )
        for j, (_offset, count) in enumerate(layout.arrays):
            if count not in (0, k):
                raise ConfigError(
                    f"message {first_index + i}: {('position', 'velocity', 'effort')[j]} has "
                    f"{count} values for {k} joints",
                    source=source,
                )

    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    unique, first_of = np.unique(lengths, return_index=True)
    for length, first in zip(unique.tolist(), first_of.tolist()):
        layout, *_ = parse(first)
        check(first, layout)
        if raws[first][1] != 1:  # big-endian: the slow path below
            continue
        rows = np.flatnonzero(lengths == length)
        block = np.frombuffer(b"".join([raws[i] for i in rows]), dtype=np.uint8).reshape(
            rows.size, length
        )
        template = block[rows.searchsorted(first)]
        match = (block[:, layout.fixed] == template[layout.fixed]).all(axis=1)
        rows, good = rows[match], block[match]
        sec = np.ascontiguousarray(good[:, 4:8]).view("<i4")[:, 0]
        nsec = np.ascontiguousarray(good[:, 8:12]).view("<u4")[:, 0]
        stamps[rows] = sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9
        for j, (offset, count) in enumerate(layout.arrays):
            if count:
                out[j][rows] = np.ascontiguousarray(good[:, offset : offset + 8 * count]).view(
                    "<f8"
                )
        done[rows] = True
    for i in np.flatnonzero(~done).tolist():
        layout, *values = parse(i)
        check(i, layout)
        stamps[i] = layout.sec + layout.nanosec * 1e-9
        for j, vals in enumerate(values):
            if vals.size:
                out[j][i] = vals
    return JointStates(stamps, list(names), out[0], out[1], out[2])


def decode_trajectory_blocks(
    raws: Sequence[bytes],
    *,
    source: str = "message",
    first_index: int = 0,
    times_ns: Sequence[int] | None = None,
    skip_corrupt: bool = False,
) -> tuple[JointStates, list[int]]:
    """Decode trajectory_msgs/msg/JointTrajectory blocks into rows, one per point.

    The rows are in the :class:`JointStates` layout: ``position``/``velocity``/``effort`` = the
    points' positions, velocities and accelerations (NaN where the points leave that array empty;
    for ride_sim's state topic the accelerations are the absolute accelerations, as its JointState
    used to carry them in effort). A row's stamp is the header stamp (``times_ns``: the message's
    bag time instead) plus the point's ``time_from_start``.

    Args:
        raws: the CDR messages.
        source: what errors name (a bag, a topic).
        first_index: the index of ``raws[0]`` in its stream, for errors.
        times_ns: the messages' bag times, ns, to stamp rows with instead of the header.
        skip_corrupt: leave out a message that is not such a block, or whose names differ from the
            first good one's, instead of raising.

    Returns:
        (the rows, the indices of the messages kept).

    Raises:
        ConfigError: a message that is not a block, or names that change (without ``skip_corrupt``).
    """
    names: list[str] | None = None
    stamps: list[np.ndarray] = []
    parts: list[list[np.ndarray]] = [[], [], []]
    kept: list[int] = []
    for i, raw in enumerate(raws):
        try:
            block = decode_trajectory_block(raw)
        except (ValueError, struct.error) as exc:
            if skip_corrupt:
                continue
            raise ConfigError(
                f"message {first_index + i} is not a JointTrajectory block: {exc}", source=source
            ) from None
        if names is None:
            names = block.names
        elif block.names != names:
            if skip_corrupt:
                continue
            raise ConfigError(
                f"joint names change at message {first_index + i}: {block.names} after {names}",
                source=source,
            )
        m = len(block.offsets_ns)
        base = block.stamp_ns if times_ns is None else int(times_ns[i])
        ns = base + np.asarray(block.offsets_ns, dtype=np.int64)
        stamps.append(
            (ns // 1_000_000_000).astype(np.float64)
            + (ns % 1_000_000_000).astype(np.float64) * 1e-9
        )
        for j, values in enumerate((block.positions, block.velocities, block.accelerations)):
            parts[j].append(values if values is not None else np.full((m, len(names)), np.nan))
        kept.append(i)
    if names is None:
        empty = np.zeros((0, 0))
        return JointStates(np.zeros(0), [], empty, empty.copy(), empty.copy()), kept
    k = len(names)
    arrays = [np.concatenate(p) if p else np.zeros((0, k)) for p in parts]
    return JointStates(
        np.concatenate(stamps) if stamps else np.zeros(0), list(names), *arrays
    ), kept


def concatenate_joint_states(parts: Sequence[JointStates]) -> JointStates:
    """One :class:`JointStates` of consecutive parts with the same names (none: an empty one)."""
    if not parts:
        return decode_joint_states([])
    if len(parts) == 1:
        return parts[0]
    return JointStates(
        np.concatenate([p.stamps_s for p in parts]),
        list(parts[0].names),
        *(
            np.concatenate([getattr(p, a) for p in parts])
            for a in ("position", "velocity", "effort")
        ),
    )
