"""ride_sim.wire.run_end: when a recorded run has ended, from summaries and a stand-in graph."""

from __future__ import annotations

import json
from types import SimpleNamespace

from ride_sim.wire.run_end import NODE_KEY, RUN_END_STATUS, RUN_END_TOPIC, RunEnd


class Graph:
    """A node's view of the graph: who publishes each topic."""

    def __init__(self, publishers: dict[str, list[str]]):
        self.publishers = publishers
        self.log = SimpleNamespace(lines=[])
        self.log.info = self.log.warning = self.log.lines.append

    def get_publishers_info_by_topic(self, topic):
        return [
            SimpleNamespace(node_namespace="/", node_name=n.lstrip("/"))
            for n in self.publishers.get(topic, [])
        ]

    def count_publishers(self, topic):
        return len(self.publishers.get(topic, []))

    def get_logger(self):
        return self.log

    def get_fully_qualified_name(self):
        return "/recorder"


def summary(name, node, counts, message="finished"):
    values = [
        SimpleNamespace(key="counts", value=json.dumps(counts)),
        SimpleNamespace(key=NODE_KEY, value=node),
    ]
    return SimpleNamespace(name=name, message=message, values=values)


def test_the_summaries_add_up_per_node_and_a_repeated_one_replaces_its_counts():
    end = RunEnd(Graph({}), end_idle_s=1.0, end_timeout_s=0.0)
    end.on_diagnostics(
        [summary("ride_sim/road/summary", "/road", {RUN_END_TOPIC: 1, "/ride_sim/road": 4})]
    )
    end.on_diagnostics(
        [summary("ride_sim/road/summary", "/road", {RUN_END_TOPIC: 1, "/ride_sim/road": 5})]
    )
    end.on_diagnostics([summary(RUN_END_STATUS, "/plant", {RUN_END_TOPIC: 2})])
    assert end.expected == {RUN_END_TOPIC: 3, "/ride_sim/road": 5}
    assert end.ended and end.plant_node == "/plant" and end.summaries_from == {"/road", "/plant"}
    assert end.missing({RUN_END_TOPIC: 3, "/ride_sim/road": 2}) == {"/ride_sim/road": 3}


def test_not_a_summary_is_ignored_and_unreadable_counts_are_warned_about():
    graph = Graph({})
    end = RunEnd(graph, end_idle_s=1.0, end_timeout_s=0.0)
    bad = summary("ride_sim/controller/summary", "/controller", {})
    bad.values[0].value = "not json"
    end.on_diagnostics([summary("ride_sim/plant", "/plant", {"x": 1}), bad])
    assert (
        end.expected == {}
        and not end.ended
        and any("unreadable" in line for line in graph.log.lines)
    )


def test_complete_once_every_topic_holds_what_was_published_and_no_node_owes_a_summary():
    graph = Graph({RUN_END_TOPIC: ["/plant", "/road"], "/ride_sim/road": ["/road"]})
    end = RunEnd(graph, end_idle_s=1.0, end_timeout_s=0.0)
    topics = [RUN_END_TOPIC, "/ride_sim/road"]
    assert not end.complete({}, topics)  # the run has not ended
    end.on_diagnostics([summary(RUN_END_STATUS, "/plant", {RUN_END_TOPIC: 1})])
    assert end.owing_summary() == {"/road"}
    assert not end.complete(
        {RUN_END_TOPIC: 1, "/ride_sim/road": 9}, topics
    )  # the road may send more
    end.on_diagnostics(
        [summary("ride_sim/road/summary", "/road", {RUN_END_TOPIC: 1, "/ride_sim/road": 9})]
    )
    end._next_check = 0.0  # (checks are at most every 50 ms)
    assert not end.complete(
        {RUN_END_TOPIC: 1, "/ride_sim/road": 9}, topics
    )  # 1 of the 2 summaries recorded
    end._next_check = 0.0
    assert end.complete({RUN_END_TOPIC: 2, "/ride_sim/road": 9}, topics)


def test_after_the_plant_left_the_timeout_gives_up_and_says_what_is_short():
    graph = Graph({"/ride_sim/road": ["/road"]})
    end = RunEnd(graph, end_idle_s=0.0, end_timeout_s=1e-9)
    end.on_diagnostics([summary(RUN_END_STATUS, "/plant", {"/ride_sim/road": 5})])
    end.complete({"/ride_sim/road": 3}, ["/ride_sim/road"])  # the plant is gone: the clock starts
    end._next_check = 0.0
    assert end.complete({"/ride_sim/road": 3}, ["/ride_sim/road"])
    assert end.short == {"/ride_sim/road": "3 of 5 recorded"}
