"""When a recorded run has ended: the nodes' summaries, what they say was published, who is left.

Free of rclpy: :class:`RunEnd` reads the summaries (DiagnosticStatus-like objects named
``.../summary``) and asks a node-like ``graph`` which nodes publish a topic. The rules are the
recorder's (:mod:`ride_sim.ros.recorder`, "End of the run").
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence

from ride_sim.wire import topics as itf

NODE_KEY = (
    "node"  # the summary's value naming the node that sent it (ride_sim.ros.runtime.NODE_KEY)
)
#: The status the plant publishes on the diagnostics topic when its last step is done.
RUN_END_STATUS = "ride_sim/plant/summary"
#: Where run summaries come (ride_sim's diagnostics topic).
RUN_END_TOPIC = itf.DIAGNOSTICS.name


class RunEnd:
    """The end of a run as the recorder sees it, from the summaries and the graph.

    Every status named ``.../summary`` counts: one per (node, status name), a repeated one
    replacing it, different ones adding up (several nodes publish on the diagnostics topic, each
    counting its own messages). The run has ended once the plant's summary (``RUN_END_STATUS``,
    message ``finished``) is in; it is complete once every recorded topic is (:meth:`complete`).

    Args:
        graph: A node: ``get_publishers_info_by_topic``, ``count_publishers``, ``get_logger`` and
            ``get_fully_qualified_name`` (the recorder itself, which owes no summary).
        end_idle_s: After the plant left, a topic no summary counts is complete once nothing
            came on it for this long, s.
        end_timeout_s: After the plant left, stop waiting this much later (0: never), s.
    """

    def __init__(self, graph, *, end_idle_s: float, end_timeout_s: float):
        self.graph = graph
        self.end_idle_s = end_idle_s
        self.end_timeout_s = end_timeout_s
        self.expected: dict[str, int] = {}  # what the summaries say was published, per topic
        self._summaries: dict[tuple[str, str], dict[str, int]] = {}  # (node, status name) -> counts
        self.summaries_from: set[str] = set()  # nodes whose summary is in
        self.plant_node: str | None = None  # the node that sent the run-end summary
        self.ended_at: float | None = None  # when the plant's summary came (time.monotonic), s
        self._plant_gone_at: float | None = None
        self.last_rx: dict[
            str, float
        ] = {}  # topic -> when its last message came (time.monotonic), s
        self._next_check = 0.0
        self.short: dict[str, str] = {}  # topics given up on at end_timeout_s -> why

    @property
    def ended(self) -> bool:
        """Whether the plant's summary is in."""
        return self.ended_at is not None

    def on_diagnostics(self, statuses: Sequence) -> None:
        """Take the summaries among ``statuses`` (DiagnosticStatus: name, message, values)."""
        log = self.graph.get_logger()
        for status in statuses:
            if not status.name.endswith("/summary"):
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                counts = json.loads(values.get("counts", "{}"))
                counts = {str(t): int(n) for t, n in counts.items()}
            except (ValueError, TypeError, AttributeError):
                log.warning(f"{status.name}: counts unreadable ({values.get('counts')!r})")
                counts = {}
            sender = values.get(NODE_KEY, "")
            if sender:
                self.summaries_from.add(sender)
            seen = self._summaries.setdefault((sender, status.name), {})
            for topic, n in counts.items():
                seen[topic] = max(seen.get(topic, 0), n)
            self.expected = {}
            for per_topic in self._summaries.values():
                for topic, n in per_topic.items():
                    self.expected[topic] = self.expected.get(topic, 0) + n
            if (
                status.name == RUN_END_STATUS
                and status.message == "finished"
                and self.ended_at is None
            ):
                self.ended_at = time.monotonic()
                self.plant_node = sender or None
                log.info(
                    "the run has ended (plant summary received); "
                    "recording until every topic is complete"
                )

    def publisher_nodes(self, topic: str) -> set[str]:
        """Fully qualified names of the nodes publishing ``topic`` now."""
        return {
            (i.node_namespace.rstrip("/") + "/" + i.node_name)
            for i in self.graph.get_publishers_info_by_topic(topic)
        }

    def owing_summary(self) -> set[str]:
        """Nodes that publish on the diagnostics topic and have not sent their summary yet."""
        return (
            self.publisher_nodes(RUN_END_TOPIC)
            - self.summaries_from
            - {self.graph.get_fully_qualified_name()}
        )

    def _plant_gone(self) -> bool:
        if self.plant_node is None:  # a summary that does not name its node: the topic's publishers
            return self.graph.count_publishers(RUN_END_TOPIC) == 0
        return self.plant_node not in self.publisher_nodes(RUN_END_TOPIC)

    def complete(self, counts: Mapping[str, int], topics: Sequence[str]) -> bool:
        """Whether the run has ended and every one of ``topics`` is complete.

        Checked at most every 50 ms; False in between.

        Args:
            counts: Messages recorded per topic.
            topics: The topics recorded or still waiting for a type.
        """
        if self.ended_at is None:
            return False
        now = time.monotonic()
        if now < self._next_check:
            return False
        self._next_check = now + 0.05
        if self._plant_gone():
            self._plant_gone_at = self._plant_gone_at or now
        else:
            self._plant_gone_at = None
        gone_for = None if self._plant_gone_at is None else now - self._plant_gone_at
        idle_s, timeout_s = self.end_idle_s, self.end_timeout_s
        owing = self.owing_summary()
        waiting = False
        for topic in topics:
            # a node still owing its summary may publish more on its topics (a road that fell
            # behind delivers its last blocks after the plant has left): wait for it
            late = sorted(owing & self.publisher_nodes(topic)) if owing else []
            expected = self.expected.get(topic)
            if not late:
                if expected is not None and counts.get(topic, 0) >= expected:
                    continue
                if self.graph.count_publishers(topic) == 0:
                    continue
            if gone_for is not None:
                if (
                    not late
                    and expected is None
                    and gone_for >= idle_s
                    and now - self.last_rx.get(topic, self.ended_at) >= idle_s
                ):
                    continue
                if timeout_s > 0 and gone_for >= timeout_s:
                    if late:
                        self.short[topic] = f"no summary from {', '.join(late)}"
                    else:
                        self.short[topic] = (
                            "still published"
                            if expected is None
                            else f"{counts.get(topic, 0)} of {expected} recorded"
                        )
                    continue
            waiting = True
        return not waiting

    def missing(self, counts: Mapping[str, int]) -> dict[str, int]:
        """Recorded topics holding fewer messages than the summaries say: {topic: missing}."""
        return {
            t: n - counts.get(t, 0)
            for t, n in self.expected.items()
            if t in counts and counts.get(t, 0) < n
        }
