"""One publisher of a topic whose messages a node takes: the first allowed one, locked to.

Free of rclpy: the node names come from a :class:`ride_sim.wire.sources.PublisherNames`.
"""

from __future__ import annotations


class SourceLock:
    """Takes messages from the first publisher allowed by ``names``; refuses others once locked.

    ``names.allowed`` says which publishers may be taken.

    Args:
        names: The node of each publisher (:class:`ride_sim.wire.sources.PublisherNames`); its
            ``allowed_node`` is the node whose messages are taken (None: any).
    """

    def __init__(self, names):
        self.names = names
        self.gid: bytes | None = (
            None  # the publisher locked to (None: none, or one without MessageInfo)
        )
        self.locked = False
        self.name: str | None = None  # its node

    def is_source(self, gid: bytes | None) -> bool:
        """Whether ``gid`` is the publisher locked to (no graph lookup: allowed when taken)."""
        return self.locked and gid == self.gid

    def refusal(self, gid: bytes | None) -> str | None:
        """Why a message of publisher ``gid`` (not the source) is refused, or None: it may lock."""
        if self.locked:
            return f"from a second sensor publisher (measurements are taken from {self.name} only)"
        if not self.names.allowed(gid):
            return f"not from the plant ({self.names.allowed_node})"
        return None

    def lock(self, gid: bytes | None) -> str:
        """Lock to publisher ``gid``; returns its node (``unknown`` without MessageInfo)."""
        self.gid, self.locked = gid, True
        self.name = self.names.resolve(gid) if gid is not None else "unknown"
        return self.name
