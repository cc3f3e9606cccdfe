"""Which publisher's commands and road samples the plant takes: the source rules, without ROS.

The plant loop locks onto one command source and one road source
(:class:`ride_sim.core.command_buffer.CommandBuffer`,
:class:`ride_sim.core.road_buffer.RoadBuffer`);
:class:`SourceArbiter` decides, from the publishers' node names, which publishers may become
those sources, hands the loop over to a new command source when the old one has left, and
records each decision on the loop (docs/CONTROLLER_INTERFACE.md).
"""

from __future__ import annotations

from typing import Protocol, Sequence

from ride_sim.core.loop_records import REJECT_SOURCE
from ride_sim.core.plant_loop import PlantLoop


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
    controller without a name), from its first publisher whose command is valid. When that
    publisher leaves the graph, the next valid one takes over (``command_source_lost``). The
    first command taken is recorded (``command_source``, naming the node); the first command of
    every other publisher too (``second_command_publisher``). Road samples are taken from the
    node named ``road_node`` (any when None).

    Args:
        names: The node of each publisher; its ``allowed`` must use ``command_node``.
        loop: The plant loop whose sources are decided.
        command_node: The node whose commands are taken (fully qualified; None: any).
        road_node: The node whose road samples are taken (fully qualified; None: any).
    """

    def __init__(
        self,
        names: PublisherLookup,
        loop: PlantLoop,
        *,
        command_node: str | None,
        road_node: str | None,
    ):
        self.names = names
        self.loop = loop
        self.command_node = command_node
        self.road_node = road_node
        self.command_source_name: str | None = None  # the node whose commands were taken first
        self._noted: set[bytes | None] = set()  # second publishers already named in a record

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
            now: Its wall time of arrival, s.
            token: Its ``header.frame_id``.
            source: Its publisher GID (None: no MessageInfo, an in-process call).

        Returns:
            What :meth:`PlantLoop.on_command` returned (True: accepted and kept).
        """
        loop = self.loop
        commands = loop.commands
        if (
            source is not None
            and commands.source is not None
            and source != commands.source
            and not self.names.present(commands.source, now)
        ):
            old = loop.release_source()
            loop.record(
                "command_source_lost", f"{self.names.name(old)} no longer publishes commands"
            )
        before = loop.counters.rejected_by_reason.get(REJECT_SOURCE, 0)
        had_source = commands.source is not None
        # (the source the loop is locked to was allowed when it was taken: no graph lookup a step)
        allowed = (source is not None and source == commands.source) or self.names.allowed(source)
        accepted = loop.on_command(
            answered, names, forces, now, token=token, source=source, source_allowed=allowed
        )
        if accepted and not had_source:
            self.command_source_name = (
                self.names.resolve(source) if source is not None else "unknown"
            )
            loop.record(
                "command_source",
                f"commands taken from {self.command_source_name}"
                + ("" if source is None else f" (publisher gid {source.hex()})"),
            )
        elif (
            loop.counters.rejected_by_reason.get(REJECT_SOURCE, 0) > before
            and source not in self._noted
        ):
            self._noted.add(source)
            taken = self.command_source_name or self.command_node
            loop.record(
                "second_command_publisher",
                f"{self.names.name(source)} also publishes commands: "
                f"rejected; commands are taken from {taken}",
            )
        return accepted

    def final_source_name(self) -> str | None:
        """The node of the command source at the end of the run, asked of the graph again.

        Its name may not have been in the graph yet when the lock was taken.
        """
        source = self.loop.commands.source
        if source is not None and isinstance(source, bytes):
            self.names.ask_again()
            self.command_source_name = self.names.name(source)
        return self.command_source_name
