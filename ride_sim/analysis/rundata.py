"""A recorded run, read back from its bag alone: the configuration and every signal by name.

Signal names are the plant's output names (``head.z.acc``, ``suspension.deflection``, ...) and
input names (``road.wheel.z``, ``actuator.suspension.force``): the same as the offline engine's
:class:`~ride_sim.core.engine.SimResult`, so a bag and an .npz compare name by name.

Two ways to read: :func:`load_run` holds every signal in memory (:class:`RunData`);
:func:`stream_run` hands the signals to a consumer chunk by chunk (:class:`RunChunk`, state and
outputs read in one pass and matched by stamp), so what it holds does not grow with the bag
(apart from a damaged bag, which the salvage reader holds whole). Both leave out the same
corrupt messages and report the same problems.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, TypeVar

import numpy as np
import yaml

from ride_sim.wire import topics
from ride_sim.bagio.layout import RECORDER_STALLS_KEY
from ride_sim.wire.joint_states import JOINT_TRAJECTORY, concatenate_joint_states
from ride_sim.bagio.reader import CHUNK_MESSAGES
from ride_sim.bagio import BagDamagedError, BagReader, JointStates
from ride_sim.core.errors import ConfigError
from ride_sim.core.runconfig import load_document

# the topics a run's bag holds (ride_sim.wire.topics is the table)
STATE = topics.STATE.name
OUTPUTS = topics.OUTPUTS.name
SENSORS = topics.SENSORS.name
COMMANDS = topics.COMMANDS.name
ROAD = topics.ROAD.name
DIAGNOSTICS = topics.DIAGNOSTICS.name
RUN_CONFIG = topics.RUN_CONFIG.name
REQUIRED = (RUN_CONFIG, STATE, OUTPUTS)


@dataclass(kw_only=True)
class RunInfo:
    """A recorded run without its signal arrays: configuration, diagnostics, problems, length.

    ``signals`` holds the signals that are in memory: every one for a :class:`RunData`, only
    those a streamed analysis kept (a sine-sweep run's spectra need the whole record) otherwise.
    """

    bag: Path
    document: dict
    rate_hz: float
    samples: int = 0  # steps read (state and outputs both present)
    t_end_s: float = 0.0  # stamp of the last step read
    diagnostics: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # what could not be read (damaged bag)
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def output(self, name: str) -> np.ndarray:
        """The signal ``name`` (a plant output or input name), shape (samples,), SI units.

        Raises:
            ConfigError: the bag has no such signal.
        """
        try:
            return self.signals[name]
        except KeyError:
            raise ConfigError(f"the bag has no signal '{name}'", source=str(self.bag)) from None

    @property
    def label(self) -> str:
        """The run's label: its controller's name."""
        return str(self.document.get("controller_name") or self.document["run"].get("controller"))

    @property
    def model_name(self) -> str:
        """The name of the run's model."""
        return str(self.document.get("model_name"))

    def model(self):
        """The model rebuilt from the specification stored in the bag."""
        from ride_sim.core.model import build_model

        return build_model(self.document["model_spec"], source=f"{self.bag} (stored model)")

    @property
    def summary(self) -> dict:
        """The values of the plant's last summary diagnostic ({} when there is none)."""
        for d in reversed(self.diagnostics):
            if d.get("name") == "ride_sim/plant/summary":
                return d.get("values", {})
        return {}


@dataclass(kw_only=True)
class RunData(RunInfo):
    """A recorded run with every signal in memory (:func:`load_run`)."""

    t_s: np.ndarray
    commands: dict[str, np.ndarray] = field(default_factory=dict)  # by actuator, with stamps

    def output_matrix(self, names) -> np.ndarray:
        """The signals ``names`` as columns, shape (samples, len(names))."""
        return np.column_stack([self.output(n) for n in names])


@dataclass
class RunChunk:
    """Consecutive steps of a run: their stamps (s) and every signal over them, by name."""

    t_s: np.ndarray
    signals: dict[str, np.ndarray]


class ChunkConsumer(Protocol):
    """What :func:`stream_run` feeds: anything with ``add(chunk)``."""

    def add(self, chunk: RunChunk) -> None:
        """Take the next :class:`RunChunk` (chunks come in step order)."""


Consumer = TypeVar("Consumer", bound=ChunkConsumer)


class StampsOutOfOrder(Exception):
    """The state or outputs stamps go backwards in bag order: only :func:`load_run` matches them."""


def _open(path: Path, salvage: bool) -> tuple[BagReader, list[str]]:
    problems: list[str] = []
    try:
        return BagReader(path), problems
    except BagDamagedError as exc:
        if not salvage:
            raise
        problems.extend(exc.problems)
        return BagReader(path, salvage=True), problems


def load_run(path: str | os.PathLike, *, salvage: bool = True) -> RunData:
    """Read a ride_sim bag; a damaged bag is read as far as it is sound.

    ``problems`` says what is missing.
    """
    path = Path(path)
    reader, problems = _open(path, salvage)
    try:
        return _load(path, reader, problems)
    except BagDamagedError as exc:
        # damage found only while reading (a corrupt record inside the file): read what is sound
        if not salvage or not reader.complete:  # already salvaging: nothing more to try
            raise
        problems.extend(exc.problems)
        return _load(path, BagReader(path, salvage=True), problems)


def stream_run(
    path: str | os.PathLike,
    consumer: Callable[[RunInfo], Consumer],
    *,
    chunk_steps: int = CHUNK_MESSAGES,
    salvage: bool = True,
) -> tuple[RunInfo, Consumer]:
    """Read a ride_sim bag chunk by chunk into a consumer.

    ``info`` has the configuration, diagnostics and ``samples`` = the steps the bag's metadata
    lists (the final ``samples`` is what was read). Steps present on only one of the state and
    outputs topics are left out, as in :func:`load_run`. When damage is found only while reading,
    the bag is read again with the salvage reader, into a new consumer.

    Args:
        path: the bag.
        consumer: ``consumer(info)`` makes the consumer, whose ``add`` gets every :class:`RunChunk`
            of at most about ``chunk_steps`` steps, in order.
        chunk_steps: steps per chunk, about.
        salvage: read a damaged bag with the salvage reader instead of raising.

    Returns:
        (the final :class:`RunInfo`: length, problems; the consumer).

    Raises:
        StampsOutOfOrder: a topic's stamps go backwards (then use :func:`load_run`).
    """
    path = Path(path)
    reader, problems = _open(path, salvage)
    try:
        return _stream(path, reader, list(problems), consumer, chunk_steps)
    except BagDamagedError as exc:
        if not salvage or not reader.complete:
            raise
        problems.extend(exc.problems)
        return _stream(path, BagReader(path, salvage=True), problems, consumer, chunk_steps)


def _header(path: Path, reader: BagReader, problems: list[str]) -> tuple[dict, list[dict]]:
    """The run document and the diagnostics.

    Raises:
        ConfigError: the bag is not a run that can be read.
    """
    topics = reader.topics
    absent = [t for t in REQUIRED if t not in topics]
    empty = [t for t in REQUIRED if t in topics and topics[t].count == 0]
    doc_text = None
    if RUN_CONFIG in empty:  # a count of 0 in the metadata: look in the storage itself
        for msg in reader.messages([RUN_CONFIG], raw=False):
            doc_text = msg.data.data
        if doc_text is not None:
            empty.remove(RUN_CONFIG)
    if absent or empty:
        # a topic can be in the bag with no message (a recorder stopped before the latched
        # run configuration arrived): say so, rather than "missing" next to its name
        have = (
            ", ".join(
                f"{t} ({topics[t].count} message{'' if topics[t].count == 1 else 's'})"
                for t in sorted(topics)
            )
            or "no topics"
        )
        damage = (
            f"; the bag is damaged: {'; '.join(dict.fromkeys(problems + list(reader.problems)))}"
            if problems or reader.problems
            else ""
        )
        what = ([f"missing {', '.join(absent)}"] if absent else []) + (
            [f"no message on {', '.join(empty)}"] if empty else []
        )
        kind = "not a ride_sim run" if absent else "cannot analyse this run"
        raise ConfigError(
            f"{kind}: {'; '.join(what)} (the bag has {have}){damage}", source=str(path)
        )
    if doc_text is None:
        for msg in reader.messages([RUN_CONFIG], raw=False):
            doc_text = msg.data.data
    if doc_text is None:
        damage = (
            f" ({'; '.join(dict.fromkeys(problems + list(reader.problems)))})"
            if problems or reader.problems
            else ""
        )
        raise ConfigError(
            f"cannot analyse this run: the message on {RUN_CONFIG} listed in the bag's "
            f"metadata could not be read{damage}",
            source=str(path),
        )
    document = load_document(doc_text, source=f"{path}:{RUN_CONFIG}")
    diagnostics = []
    if DIAGNOSTICS in topics:
        for msg in reader.messages([DIAGNOSTICS], raw=False):
            for status in msg.data.status:
                values = {}
                for kv in status.values:
                    try:
                        values[kv.key] = json.loads(kv.value)
                    except (ValueError, TypeError):
                        values[kv.key] = kv.value
                diagnostics.append(
                    {
                        "stamp_ns": msg.timestamp_ns,
                        "name": status.name,
                        "message": status.message,
                        "level": int(status.level),
                        "values": values,
                    }
                )
    problems.extend(recording_problems(path, reader, diagnostics))
    return document, diagnostics


#: {node: the topics only it publishes} (the diagnostics topic has several publishers)
_SOLE_PUBLISHER_TOPICS = {
    node: tuple(t.name for t in topics.TOPICS if t.publisher == node)
    for node in ("plant", "road", "controller")
}


def _last_summary(diagnostics: list[dict], node: str) -> dict | None:
    """The values of the last ``ride_sim/<node>/summary`` status in ``diagnostics``, or None."""
    name = f"ride_sim/{node}/summary"
    return next((d["values"] for d in reversed(diagnostics) if d["name"] == name), None)


def recording_problems(path: Path, reader: BagReader, diagnostics: list[dict]) -> list[str]:
    """The faults of the run that the bag itself shows, as a finished run reports them.

    As ride_sim.app.cosim.summary_problems does: the messages the plant, the road and the
    controller say they published (their summaries' ``counts``) that the bag does not hold, steps
    on a held road sample, and times the recorder did not run. (Fail-safe steps: see
    ride_sim.analysis.report_run.)
    """
    out = []
    for node, node_topics in _SOLE_PUBLISHER_TOPICS.items():
        counts = (_last_summary(diagnostics, node) or {}).get("counts")
        published = counts if isinstance(counts, dict) else {}
        for topic in node_topics:
            n = published.get(topic)
            got = reader.topics[topic].count if topic in reader.topics else 0
            if isinstance(n, int) and got < n:
                out.append(f"{topic}: {n - got} of {n} published messages not in the bag")
    summary = _last_summary(diagnostics, "plant")
    if summary is not None:
        held = summary.get("road_held_steps")
        if isinstance(held, int) and held > 0:
            out.append(
                f"{held} steps ran on a held road sample (the road's samples came late or not at "
                "all)"
            )
    for stall in _recorder_stalls(path):
        out.append(
            f"the recorder did not run for {stall.get('duration_s', 0):.1f} s (after sim time "
            f"{stall.get('after_stamp_s', 0):g} s): messages sent meanwhile may be missing"
        )
    return out


def _recorder_stalls(path: Path) -> list[dict]:
    """What the recorder wrote under RECORDER_STALLS_KEY in metadata.yaml (none: [])."""
    try:
        info = yaml.safe_load((Path(path) / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"
        ]
        stalls = json.loads((info.get("custom_data") or {}).get(RECORDER_STALLS_KEY, "[]"))
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return []
    return [s for s in stalls if isinstance(s, dict)] if isinstance(stalls, list) else []


def _corrupt_note(topic: str, left_out: int, messages: int) -> str:
    return f"{topic}: {left_out} of {messages} messages corrupt, left out"


def _length_problems(
    document: dict, rate: float, samples: int, gaps: int, first_gap_s: float
) -> list[str]:
    out = []
    expected = int(document["run"].get("duration_s", 0) * rate + 0.5)
    if samples < expected:
        out.append(f"{samples} of {expected} steps recorded")
    if gaps:
        out.append(f"{gaps} gaps in the state stream (first after t = {first_gap_s:.4f} s)")
    return out


def _load(path: Path, reader: BagReader, problems: list[str]) -> RunData:
    with reader:
        topics = reader.topics
        document, diagnostics = _header(path, reader, problems)
        rate = float(document["run"]["rate_hz"])
        state = _joint_states(reader, STATE, problems)
        outputs = _joint_states(reader, OUTPUTS, problems)
        signals: dict[str, np.ndarray] = {}
        t = state.stamps_s
        for j, dof in enumerate(state.names):
            signals[f"{dof}.pos"] = state.position[:, j]
            signals[f"{dof}.vel"] = state.velocity[:, j]
            signals[f"{dof}.acc"] = state.effort[:, j]
        if outputs.stamps_s.size != t.size or not np.array_equal(outputs.stamps_s, t):
            t, signals = _align(t, signals, outputs)
        else:
            for j, name in enumerate(outputs.names):
                signals[name] = outputs.position[:, j]
        commands = {}
        if COMMANDS in topics and topics[COMMANDS].count:
            cmd = _joint_states(reader, COMMANDS, problems)
            commands["stamp_s"] = cmd.stamps_s
            for j, name in enumerate(cmd.names):
                commands[name] = cmd.effort[:, j]
        problems.extend(reader.problems)
    gaps, first_gap_s = 0, 0.0
    if t.size > 1:
        at = np.flatnonzero(np.diff(np.round(t * rate).astype(np.int64)) != 1)
        if at.size:
            gaps, first_gap_s = int(at.size), float(t[at[0]])
    problems.extend(_length_problems(document, rate, int(t.size), gaps, first_gap_s))
    # the open error and the salvage reader report the same damage
    problems = list(dict.fromkeys(problems))
    return RunData(
        bag=path,
        document=document,
        rate_hz=rate,
        samples=int(t.size),
        t_end_s=float(t[-1]) if t.size else 0.0,
        diagnostics=diagnostics,
        problems=problems,
        signals=signals,
        t_s=t,
        commands=commands,
    )


def _joint_states(reader: BagReader, topic: str, problems: list[str]) -> JointStates:
    """The topic's JointStates; corrupt messages are left out (and counted in problems)."""
    stream = reader.iter_joint_states([topic], skip_corrupt=True)
    result = concatenate_joint_states([chunk for _t, chunk in stream])
    if stream.left_out[topic]:
        problems.append(_corrupt_note(topic, stream.left_out[topic], stream.messages[topic]))
    return result


def _align(t: np.ndarray, signals: dict, outputs) -> tuple[np.ndarray, dict]:
    """Keep the steps present in both the state and the outputs streams (a damaged bag)."""
    steps_state = np.round(t * 1e9).astype(np.int64)
    steps_out = np.round(outputs.stamps_s * 1e9).astype(np.int64)
    common, i_state, i_out = np.intersect1d(steps_state, steps_out, return_indices=True)
    aligned = {k: v[i_state] for k, v in signals.items()}
    for j, name in enumerate(outputs.names):
        aligned[name] = outputs.position[i_out, j]
    return t[i_state], aligned


# ----------------------------------------------------------------------------------------------
# streaming


class _Pending:
    """Rows of one topic read but not yet matched.

    Integer stamps (ns), float stamps (s), values (names x rows).
    """

    def __init__(self, topic: str):
        self.topic = topic
        self.ns = np.zeros(0, dtype=np.int64)
        self.t = np.zeros(0)
        self.values: np.ndarray | None = None
        self.names: list[str] | None = None
        self.last_ns: int | None = None  # newest stamp seen

    def add(self, t_s: np.ndarray, names: list[str], values: np.ndarray) -> None:
        """Append rows; ``values`` is (signals, rows).

        Duplicated stamps keep their first row; a stamp going back raises.
        """
        ns = np.round(t_s * 1e9).astype(np.int64)
        if ns.size == 0:
            return
        step = np.diff(ns, prepend=ns[0] - 1 if self.last_ns is None else self.last_ns)
        if np.any(step < 0):
            raise StampsOutOfOrder(f"{self.topic}: a stamp goes back in bag order")
        keep = step > 0
        if self.names is None:
            self.names = names
            self.values = np.zeros((values.shape[0], 0))
        self.last_ns = int(ns[-1])
        if not keep.all():
            ns, t_s, values = ns[keep], t_s[keep], values[:, keep]
        self.ns = np.concatenate([self.ns, ns])
        self.t = np.concatenate([self.t, t_s])
        self.values = np.concatenate([self.values, values], axis=1)

    def take(self, upto_ns: int | None) -> None:
        """Drop every row up to ``upto_ns`` (None: all)."""
        n = (
            self.ns.size
            if upto_ns is None
            else int(np.searchsorted(self.ns, upto_ns, side="right"))
        )
        self.ns, self.t, self.values = self.ns[n:], self.t[n:], self.values[:, n:]


def _state_rows(chunk: JointStates) -> tuple[list[str], np.ndarray]:
    names = [f"{dof}.{q}" for dof in chunk.names for q in ("pos", "vel", "acc")]
    values = np.empty((len(names), chunk.stamps_s.size))
    values[0::3] = chunk.position.T
    values[1::3] = chunk.velocity.T
    values[2::3] = chunk.effort.T
    return names, values


def _matched(state: _Pending, outputs: _Pending, final: bool) -> RunChunk | None:
    """The steps both topics have, up to the newest stamp both have seen (everything when final)."""
    if state.names is None or outputs.names is None:
        return None
    horizon = None if final else min(state.last_ns, outputs.last_ns)
    n_s = (
        state.ns.size if horizon is None else int(np.searchsorted(state.ns, horizon, side="right"))
    )
    n_o = (
        outputs.ns.size
        if horizon is None
        else int(np.searchsorted(outputs.ns, horizon, side="right"))
    )
    if n_s == n_o and np.array_equal(state.ns[:n_s], outputs.ns[:n_o]):
        i_s = i_o = slice(0, n_s)
        count = n_s
    else:
        _c, i_s, i_o = np.intersect1d(
            state.ns[:n_s], outputs.ns[:n_o], assume_unique=True, return_indices=True
        )
        count = i_s.size
    chunk = None
    if count:
        t = state.t[i_s]
        sv, ov = state.values[:, i_s], outputs.values[:, i_o]
        signals = {name: sv[j] for j, name in enumerate(state.names)}
        signals.update({name: ov[j] for j, name in enumerate(outputs.names)})
        chunk = RunChunk(t, signals)
    state.take(horizon)
    outputs.take(horizon)
    return chunk


def _stream(
    path: Path,
    reader: BagReader,
    problems: list[str],
    make: Callable[[RunInfo], Consumer],
    chunk_steps: int,
) -> tuple[RunInfo, Consumer]:
    with reader:
        document, diagnostics = _header(path, reader, problems)
        rate = float(document["run"]["rate_hz"])
        listed = reader.topics[STATE].count
        per_message = 1
        if reader.topics[STATE].msgtype == JOINT_TRAJECTORY:  # blocks of state_block_samples steps
            per_message = max(1, int(document["run"].get("state_block_samples", 1)))
            listed *= per_message
        info = RunInfo(
            bag=path,
            document=document,
            rate_hz=rate,
            samples=listed,
            diagnostics=diagnostics,
            problems=list(problems),
        )
        consumer = make(info)
        state, outputs = _Pending(STATE), _Pending(OUTPUTS)
        samples, gaps, first_gap_s = 0, 0, 0.0
        last_step: int | None = None
        t_end = 0.0

        def deliver(chunk: RunChunk | None) -> None:
            nonlocal samples, gaps, first_gap_s, last_step, t_end
            if chunk is None:
                return
            t = chunk.t_s
            steps = np.round(t * rate).astype(np.int64)
            jumps = np.diff(steps, prepend=steps[0] - 1 if last_step is None else last_step)
            at = np.flatnonzero(jumps != 1)
            if last_step is None:
                at = at[at > 0]
            if at.size:
                if not gaps:
                    first_gap_s = float(t[at[0] - 1]) if at[0] > 0 else t_end
                gaps += int(at.size)
            last_step = int(steps[-1])
            samples += t.size
            t_end = float(t[-1])
            consumer.add(chunk)

        stream = reader.iter_joint_states(
            [STATE, OUTPUTS], chunk_messages=max(1, chunk_steps // per_message), skip_corrupt=True
        )
        for topic, js in stream:
            if topic == STATE:
                state.add(js.stamps_s, *_state_rows(js))
            else:
                outputs.add(js.stamps_s, list(js.names), js.position.T)
            deliver(_matched(state, outputs, final=False))
        deliver(_matched(state, outputs, final=True))
        for topic in (STATE, OUTPUTS):
            if stream.left_out[topic]:
                problems.append(
                    _corrupt_note(topic, stream.left_out[topic], stream.messages[topic])
                )
        problems.extend(reader.problems)
    problems.extend(_length_problems(document, rate, samples, gaps, first_gap_s))
    info.samples, info.t_end_s = samples, t_end
    info.problems = list(dict.fromkeys(problems))
    return info, consumer
