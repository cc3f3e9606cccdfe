"""ride_sim.wire.sources: naming publishers by GID from the graph (a stand-in graph, no ROS)."""

from __future__ import annotations

import time
from types import SimpleNamespace

from ride_sim.wire.sources import PublisherNames, gid_key, publisher_gid

PLANT = bytes(range(16))
FORGER = bytes(range(16, 32))


class Graph:
    """A node's view of the graph: ``get_publishers_info_by_topic`` over ``endpoints``, counted."""

    def __init__(self, *endpoints):
        self.endpoints = list(endpoints)
        self.asked = 0

    def get_publishers_info_by_topic(self, topic):
        self.asked += 1
        return list(self.endpoints)


def endpoint(gid: bytes, name: str, namespace: str = "/"):
    # TopicEndpointInfo gives the GID as a list of ints (24 of them; the first 16 are the GID)
    return SimpleNamespace(endpoint_gid=list(gid) + [0] * 8, node_name=name, node_namespace=namespace)


def test_gids_of_message_info_and_of_the_graph_are_the_same_key():
    assert gid_key({"data": PLANT + b"\0" * 8}) == gid_key(list(PLANT) + [0] * 8) == PLANT
    assert publisher_gid({"publisher_gid": {"data": PLANT}}) == PLANT
    assert publisher_gid(None) is None and publisher_gid({}) is None


def test_publishers_are_named_by_gid_and_only_the_allowed_node_passes():
    graph = Graph(endpoint(PLANT, "plant"), endpoint(FORGER, "forger", "/lab/"))
    names = PublisherNames(graph, "/ride_sim/sensors", "/plant")
    assert names.allowed(PLANT) and not names.allowed(FORGER)
    assert names.name(FORGER) == "/lab/forger"
    assert names.allowed(None)  # no MessageInfo (an in-process call)
    assert PublisherNames(graph, "/ride_sim/sensors", None).allowed(FORGER)  # no name: anyone


def test_a_publisher_the_graph_does_not_name_yet_is_waited_for_once():
    graph = Graph(endpoint(PLANT, "_NODE_NAME_UNKNOWN_"))  # the endpoint before its node's name
    names = PublisherNames(graph, "/ride_sim/sensors", "/plant")
    start = time.perf_counter()
    assert "unknown node" in names.resolve(PLANT, wait_s=0.2)
    assert time.perf_counter() - start >= 0.2 and graph.asked > 1  # it asked again meanwhile
    # once per publisher: no second wait, so the graph is asked at most once more (after
    # SOURCE_CHECK_S), not again and again as while waiting; counted, not timed (a loaded machine)
    asked = graph.asked
    assert not names.allowed(PLANT) and graph.asked - asked <= 1
    graph.endpoints = [endpoint(PLANT, "plant")]
    names.ask_again()
    assert names.name(PLANT) == "/plant" and names.allowed(PLANT)


def test_no_wait_while_the_owner_may_not_wait():
    graph = Graph()
    names = PublisherNames(graph, "/ride_sim/sensors", "/plant", may_wait=lambda: False)
    assert not names.allowed(PLANT)
    assert graph.asked <= 1  # asked once, no wait (a wait asks the graph again every few ms)


def test_presence_is_asked_of_the_graph_at_most_every_check_period():
    graph = Graph(endpoint(PLANT, "plant"))
    names = PublisherNames(graph, "/ride_sim/sensors", "/plant")
    now = time.perf_counter()
    assert names.present(PLANT, now)
    graph.endpoints = []
    assert names.present(PLANT, now + 0.01) and graph.asked == 1  # (cached)
    assert not names.present(PLANT, now + 1.0) and graph.asked == 2
