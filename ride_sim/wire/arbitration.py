"""Which publisher's commands and road samples the plant takes: the source rules, without ROS.

The plant loop locks onto one command source and one road source
(:class:`ride_sim.core.command_buffer.CommandBuffer`,
:class:`ride_sim.core.road_buffer.RoadBuffer`);
:class:`SourceArbiter` decides, from the publishers' node names, which publishers may become
those sources, hands the loop over to a new command source when the old one has fallen silent
or left, records each decision on the loop and logs refused commands at once
(docs/CONTROLLER_INTERFACE.md).
"""

from __future__ import annotations

from typing import Callable, Protocol, Sequence

from ride_sim.core.loop_records import REJECT_MALFORMED, REJECT_SOURCE, REJECT_STAMP, REJECT_TOKEN
from ride_sim.core.plant_loop import PlantLoop

#: How long the command source may send nothing before a valid command of another allowed
#: publisher takes its place, s of wall time. A killed controller stays matched, and in the ROS
#: graph, until its participant's lease runs out (Fast DDS: 20 s); DDS liveliness would need a
#: finite lease offered by every controller's writer. The command stream is the source's
#: heartbeat instead: a live controller answers every measurement (bench/DESIGN_NOTES.md,
#: "A restarted controller: why silence, not the graph").
SOURCE_SILENT_S = 0.5

#: Refusals that :class:`SourceArbiter` logs at once (a source refusal has its own record).
LOGGED_REASONS = (REJECT_TOKEN, REJECT_STAMP, REJECT_MALFORMED)

#: After the first logged refusal of a reason, at most one more line per this many s (wall).
REFUSAL_LOG_S = 5.0

#: How many publishers' first command times are kept (a flood of new GIDs must not grow memory).
MAX_TRACKED = 256


class PublisherLookup(Protocol):
    """The node behind a publisher GID (:class:`ride_sim.wire.sources.PublisherNames`)."""

    def name(self, gid: bytes) -> str:
        """The node that owns publisher ``gid`` ("an unknown node (gid ...)" until known)."""
        ...

    def resolve(self, gid: bytes) -> str:
        """:meth:`name`, waiting a moment for the graph to show the publisher's node."""
        ...

    def allowed(self, gid: bytes | None) -> bool:
        """Whether publisher ``gid`` is of the allowed node (None: no MessageInfo, allowed)."""
        ...

    def present(self, gid: bytes, now: float) -> bool:
        """Whether publisher ``gid`` is still on the topic (``now``: time.perf_counter(), s)."""
        ...

    def ask_again(self) -> None:
        """Let the next :meth:`name` ask the graph at once (the name may have come meanwhile)."""
        ...


class SourceArbiter:
    """The source rules of the plant's commands and road samples.

    Commands are taken from the node named ``command_node`` (any node when None: an external
    controller without a name), from its first publisher whose command is valid. Exactly one
    publisher is the source at a time; another one takes over only once the source is gone
    (``command_source_lost``): it has sent nothing for :data:`SOURCE_SILENT_S` while the
    other's valid commands come (a crashed or restarted controller; a live controller answers
    every measurement), or it has left the ROS graph. The first command taken is recorded
    (``command_source``, naming the node, the publisher GID and how long after that publisher's
    first command it was taken); the first command of every other publisher too
    (``second_command_publisher``, naming both publishers, by GID as well when they share a node
    name). Road samples are taken from the node named ``road_node`` (any when None).

    Refusals for token, stamp or malformed content are logged through ``log`` at once, one
    line naming the publisher, the reason and the fix, then at most one line per reason every
    :data:`REFUSAL_LOG_S` (the loop's records reach the diagnostics topic with the next step,
    and a loop waiting for its first valid command takes none).

    Args:
        names: The node of each publisher; its ``allowed`` must use ``command_node``.
        loop: The plant loop whose sources are decided.
        command_node: The node whose commands are taken (fully qualified; None: any).
        road_node: The node whose road samples are taken (fully qualified; None: any).
        log: Called with each refusal line (a warning logger); None: not logged.
    """

    def __init__(
        self,
        names: PublisherLookup,
        loop: PlantLoop,
        *,
        command_node: str | None,
        road_node: str | None,
        log: Callable[[str], None] | None = None,
    ):
        self.names = names
        self.loop = loop
        self.command_node = command_node
        self.road_node = road_node
        self.log = log
        self.command_source_name: str | None = None  # the node whose commands were taken first
        self._noted: set[bytes | None] = set()  # second publishers already named in a record
        self._source_seen: float | None = None  # wall time of the source's latest message, s
        # reason -> [wall time of its latest line (s), refusals since that line]
        self._refusals: dict[str, list] = {}
        # publishers not (yet) the source -> wall time of their first command, s (bounded)
        self._first_seen: dict[bytes, float] = {}

    def road_allowed(self, source: bytes | None) -> tuple[bool, str | None]:
        """Whether road samples of publisher ``source`` may be taken, and (if not) its node.

        The source the loop is locked to was allowed when it was taken: no graph lookup a block.
        """
        allowed = (
            self.road_node is None
            or source is None
            or source == self.loop.roads.source
            or self.names.resolve(source) == self.road_node
        )
        return allowed, None if allowed else self.names.name(source)

    def describe(self, gid: bytes | None) -> str:
        """A publisher in words: its node and its GID (None: a call without MessageInfo)."""
        if gid is None:
            return "a publisher without MessageInfo"
        return f"{self.names.name(gid)} (publisher gid {gid.hex()})"

    def source_gone(self, now: float) -> str | None:
        """Why the command source counts as gone at wall time ``now`` (s), or None: it is live.

        Gone: silent for :data:`SOURCE_SILENT_S` (no message since), or no longer in the graph.
        """
        source = self.loop.commands.source
        if source is None:
            return None
        if self._source_seen is not None and now - self._source_seen >= SOURCE_SILENT_S:
            return (
                f"has sent no command for {now - self._source_seen:.2f} s "
                "(crashed or restarted?)"
            )
        if isinstance(source, bytes) and not self.names.present(source, now):
            return "has left the ROS graph"
        return None

    def take_command(
        self,
        answered: int | None,
        names: Sequence[str],
        forces: Sequence[float],
        now: float,
        *,
        token: str | None,
        source: bytes | None,
    ) -> bool:
        """Hand a command to the loop (:meth:`PlantLoop.on_command`) under the source rules.

        Args:
            answered: The step whose measurement it answers (None: its stamp is no step's).
            names: The actuators it names.
            forces: One force per name, N.
            now: Its wall time of arrival, s (time.perf_counter()).
            token: Its ``header.frame_id``.
            source: Its publisher GID (None: no MessageInfo, an in-process call).

        Returns:
            What :meth:`PlantLoop.on_command` returned (True: accepted and kept).
        """
        loop = self.loop
        commands = loop.commands
        is_source = commands.source is not None and source == commands.source
        # (the source the loop is locked to was allowed when it was taken: no graph lookup a step)
        allowed = is_source or self.names.allowed(source)
        if is_source:
            self._source_seen = now
        elif source is not None and len(self._first_seen) < MAX_TRACKED:
            self._first_seen.setdefault(source, now)
        if not is_source and source is not None and commands.source is not None and allowed:
            why = self.source_gone(now)
            if why is not None:
                old = loop.release_source()
                loop.record("command_source_lost", f"{self.describe(old)} {why}")
        counters = loop.counters
        before = counters.rejected_by_reason.get(REJECT_SOURCE, 0)
        rejected_before = counters.commands_rejected
        had_source = commands.source is not None
        accepted = loop.on_command(
            answered, names, forces, now, token=token, source=source, source_allowed=allowed
        )
        if accepted and not had_source:
            self._source_seen = now
            self.command_source_name = (
                self.names.resolve(source) if source is not None else "unknown"
            )
            if source is None:
                where = ""
            else:
                waited = now - self._first_seen.pop(source, now)
                where = f" (publisher gid {source.hex()}; {waited:.3f} s after its first command)"
            loop.record("command_source", f"commands taken from {self.command_source_name}{where}")
        elif counters.rejected_by_reason.get(REJECT_SOURCE, 0) > before:
            if source not in self._noted:
                self._noted.add(source)
                loop.record("second_command_publisher", self._second_publisher(source))
        elif counters.commands_rejected > rejected_before and commands.last_rejection:
            self._log_refusal(*commands.last_rejection, source, now)
        return accepted

    def _second_publisher(self, gid: bytes | None) -> str:
        """The ``second_command_publisher`` record of publisher ``gid``: it, and whose are taken.

        Publishers of one node name are told apart by their GIDs.
        """
        source = self.loop.commands.source
        if isinstance(source, bytes) and gid is not None:
            new, taken = self.names.name(gid), self.names.name(source)
            if new == taken:
                return (
                    f"a second publisher of {new} (publisher gid {gid.hex()}) also publishes "
                    f"commands: rejected; commands are taken from its publisher gid "
                    f"{source.hex()} (one node name started twice?)"
                )
            return f"{new} also publishes commands: rejected; commands are taken from {taken}"
        who = self.describe(gid) if gid is None else self.names.name(gid)
        if source is not None or self.command_node is None:
            taken = self.command_source_name or "the first publisher whose command is valid"
        else:
            taken = f"{self.command_node} only"
        return f"{who} also publishes commands: rejected; commands are taken from {taken}"

    def _log_refusal(self, reason: str, detail: str, source: bytes | None, now: float) -> None:
        """Log a refusal of ``reason`` at once, then at most once per :data:`REFUSAL_LOG_S`."""
        if self.log is None or reason not in LOGGED_REASONS:
            return
        entry = self._refusals.setdefault(reason, [None, 0])
        entry[1] += 1
        if entry[0] is not None and now - entry[0] < REFUSAL_LOG_S:
            return
        total = self.loop.counters.rejected_by_reason.get(reason, 0)
        since = "" if entry[0] is None else f", {entry[1]} since the last line"
        entry[0], entry[1] = now, 0
        self.log(
            f"command of {self.describe(source)} refused ({reason}): {detail} "
            f"[{total} refused for this reason so far{since}; "
            f"next line in {REFUSAL_LOG_S:g} s at the earliest]"
        )

    def final_source_name(self) -> str | None:
        """The node of the command source at the end of the run, asked of the graph again.

        Its name may not have been in the graph yet when the lock was taken.
        """
        source = self.loop.commands.source
        if source is not None and isinstance(source, bytes):
            self.names.ask_again()
            self.command_source_name = self.names.name(source)
        return self.command_source_name
