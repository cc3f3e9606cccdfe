"""Whose messages a node takes: the node behind each publisher of a topic, from the ROS graph.

The plant takes commands from one node only (its ``command_node``), the controller takes
measurements from one node only (its ``plant_node``); both tell publishers apart by the GID in
the MessageInfo of each message (:class:`ride_sim.ros.runtime.InfoInbox`) and name them from
``get_publishers_info_by_topic``. :class:`PublisherNames` is that lookup, shared by both.

This catches mistakes (a second controller, a test publisher, a process of another run), not
attacks: any process in the domain can take any node name (docs/CONTROLLER_INTERFACE.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

NAME_WAIT_S = 10.0  # how long a node waits, once per publisher, for the graph to name its node
# (outside a running realtime loop; the graph can show an endpoint seconds before its node on a
# loaded machine, and a legitimate peer rejected meanwhile would cost the run steps)
# how often the graph is asked again (names of new publishers, a source's presence)
SOURCE_CHECK_S = 0.5


def gid_key(gid) -> bytes:
    """A publisher GID (MessageInfo's dict or TopicEndpointInfo's list of ints) as bytes."""
    if isinstance(gid, dict):
        gid = gid.get("data", b"")
    return bytes(gid)[:16]


def publisher_gid(info) -> bytes | None:
    """The publisher GID of a message's MessageInfo (None: no MessageInfo, an in-process call)."""
    return gid_key(info["publisher_gid"]) if info and info.get("publisher_gid") else None


class PublisherNames:
    """The nodes behind the publishers of ``topics``, by publisher GID.

    Names are fully qualified. GIDs are unique across topics, so one lookup can name the publishers
    of several.

    Args:
        node: the rclpy node whose graph is asked.
        topics: the topic (or topics) whose publishers are named; :meth:`present` looks at the
            first.
        allowed_node: the node whose messages may be taken (None: any).
        may_wait: a callable: whether :meth:`resolve` may wait for the graph now (False while a
            wall-clock loop runs).
    """

    def __init__(
        self,
        node,
        topics: str | Sequence[str],
        allowed_node: str | None,
        *,
        may_wait: Callable[[], bool] = lambda: True,
    ):
        self._node = node
        self.topics = (topics,) if isinstance(topics, str) else tuple(topics)
        self.allowed_node = allowed_node
        self._may_wait = may_wait
        self.names: dict[bytes, str] = {}  # gid -> node name (from the graph)
        # publishers whose node the graph did not name in NAME_WAIT_S
        self._unresolved: set[bytes] = set()
        self._names_checked_at = self._present_checked_at = -1e9
        self._present = True

    def ask_again(self) -> None:
        """Let the next :meth:`name` ask the graph at once (the name may have come meanwhile)."""
        self._names_checked_at = -1e9

    def name(self, gid: bytes) -> str:
        """The node that owns publisher ``gid``; "an unknown node (gid ...)" until the graph has it.

        The graph is asked once per new publisher, and at most every SOURCE_CHECK_S for one it does
        not show yet.
        """
        now = time.perf_counter()
        if gid not in self.names and now - self._names_checked_at >= SOURCE_CHECK_S:
            self._names_checked_at = now
            for topic in self.topics:
                for endpoint in self._node.get_publishers_info_by_topic(topic):
                    if endpoint.node_name.startswith("_NODE_"):
                        continue  # the graph has the endpoint, not yet its node
                    ns = endpoint.node_namespace.rstrip("/")
                    self.names[gid_key(endpoint.endpoint_gid)] = f"{ns}/{endpoint.node_name}"
        return self.names.get(gid, f"an unknown node (gid {gid.hex()})")

    def resolve(self, gid: bytes, wait_s: float = NAME_WAIT_S) -> str:
        """:meth:`name`, waiting up to ``wait_s`` s for the graph to show the publisher's node.

        A publisher's endpoint can come before its node's name. Waits once per publisher, and never
        while ``may_wait()`` is False.
        """
        if not self._may_wait():
            wait_s = 0.0  # never stall a wall-clock loop: an unnamed publisher is asked again later
        end = time.perf_counter() + wait_s
        while gid not in self.names and time.perf_counter() < end and gid not in self._unresolved:
            self.ask_again()
            self.name(gid)
            if gid not in self.names:
                time.sleep(0.005)
        if gid not in self.names:
            self._unresolved.add(gid)
        return self.name(gid)

    def allowed(self, gid: bytes | None) -> bool:
        """Whether publisher ``gid`` is of the node named ``allowed_node``.

        True for anyone when ``allowed_node`` is None, and for a message without MessageInfo (None).
        """
        if self.allowed_node is None or gid is None:
            return True
        return self.resolve(gid) == self.allowed_node

    def present(self, gid: bytes, now: float) -> bool:
        """Whether publisher ``gid`` is still on the first topic.

        The graph is asked at most every SOURCE_CHECK_S: a second publisher's messages, each of
        which asks, must not load the loop.

        Args:
            gid: the publisher's GID key.
            now: time.perf_counter() now, s.
        """
        if now - self._present_checked_at >= SOURCE_CHECK_S:
            self._present_checked_at = now
            self._present = any(
                gid_key(e.endpoint_gid) == gid
                for e in self._node.get_publishers_info_by_topic(self.topics[0])
            )
        return self._present
