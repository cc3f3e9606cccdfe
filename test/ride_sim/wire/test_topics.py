"""ride_sim.wire.topics: the names nodes use, the names in a bag, namespaces."""

from __future__ import annotations

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.wire import topics as itf


def test_every_topic_but_the_clock_is_relative_and_its_root_name_is_the_bag_name():
    for topic in itf.TOPICS:
        if topic is itf.CLOCK:
            assert topic.relative == "/clock"  # absolute by ROS convention: remapped per run
        else:
            assert not topic.relative.startswith("/")
            # resolved in the root namespace, a relative name is the table's name
            assert "/" + topic.relative == topic.name
        assert topic.spec.split("|")[0] == topic.relative


@pytest.mark.parametrize("resolved, namespace, stored", [
    ("/car1/ride_sim/sensors", "/car1", "/ride_sim/sensors"),
    ("/car1/clock", "/car1", "/clock"),  # the remapped clock of a namespaced run
    ("/fleet/car1/ride_sim/road", "/fleet/car1", "/ride_sim/road"),
    ("/ride_sim/sensors", "/", "/ride_sim/sensors"),  # the root: as resolved
    ("/rosout", "/car1", "/rosout"),  # outside the namespace: as resolved
    ("/car10/ride_sim/sensors", "/car1", "/car10/ride_sim/sensors"),  # a prefix, not a namespace
])
def test_bag_name_is_the_name_relative_to_the_recorders_namespace(resolved, namespace, stored):
    assert itf.bag_name(resolved, namespace) == stored


def test_bag_name_inverts_resolving_a_relative_name_in_any_namespace():
    for namespace in ("/", "/car1", "/a/b"):
        prefix = namespace.rstrip("/")
        for topic in itf.TOPICS:
            resolved = prefix + "/" + topic.name.lstrip("/")
            assert itf.bag_name(resolved, namespace) == topic.name


@pytest.mark.parametrize("name, namespace, qualified", [
    ("road", "/car1", "/car1/road"),
    ("road", "/", "/road"),
    ("/road", "/car1", "/road"),  # fully qualified: kept
    ("", "/car1", ""),  # '': any node
    (" plant ", "/a/b", "/a/b/plant"),
])
def test_qualified_node_name(name, namespace, qualified):
    assert itf.qualified_node_name(name, namespace) == qualified


@pytest.mark.parametrize("text, namespace", [
    ("car1", "/car1"), ("/car1", "/car1"), ("/car1/", "/car1"), ("fleet/car_1", "/fleet/car_1"),
    ("", "/"), ("/", "/"),
])
def test_check_namespace_accepts_ros_namespaces(text, namespace):
    assert itf.check_namespace(text) == namespace


@pytest.mark.parametrize("text", ["1car", "car-1", "car 1", "a//b", "car1/~x", "ca__r", "wägen"])
def test_check_namespace_refuses_what_ros_refuses_naming_the_key(text):
    with pytest.raises(ConfigError) as info:
        itf.check_namespace(text, key="--namespace")
    assert info.value.key == "--namespace" and repr(text)[1:-1] in str(info.value)


def test_namespace_ros_args_move_every_node_and_its_clock():
    assert itf.namespace_ros_args("/") == []
    assert itf.namespace_ros_args("/car1") == ["-r", "__ns:=/car1", "-r", "/clock:=/car1/clock"]
