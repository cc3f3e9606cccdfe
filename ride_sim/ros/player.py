"""Player node and ``ride-sim play BAG``: republish a bag's topics with their original timing.

As a ROS 2 user runs it::

    ros2 run ride_sim player --ros-args -p bag:=out/bags/hc -p rate_factor:=2.0

Messages are published as the exact bytes recorded (``publish`` of serialized data), at the
bag's time stamps scaled by ``rate_factor`` (2 = twice as fast), with discovery limited to this
machine, in the caller's ROS domain (``ROS_DOMAIN_ID``; ``ride-sim play --domain-id N``). Latched
topics (the run configuration) are re-offered transient-local. Other tools or a new controller
can listen. The player exits by itself (code 0) once the last message is delivered.

Each bag topic is published in the player's namespace, as the recorder stored it relative to
its own (:func:`ride_sim.wire.topics.bag_name`): ``/ride_sim/sensors`` of a bag is
``/ride_sim/sensors`` played in the root namespace and ``/car1/ride_sim/sensors`` played with
``-r __ns:=/car1`` (``/clock`` is ``/car1/clock`` there, as in a namespaced run).

It refuses (one line, exit code 2) to publish where a live run is: a node named ``plant`` in its
namespace, another publisher of the run configuration, or another publisher on a topic it would
play, seen in the ROS graph during the first ``discovery_s`` or while playing. A played bag
there would mix with the run's own bag. (This reads the graph; it is not access control: see
the README on what the domain and the run token do and do not protect against.)

Parameters (:data:`ride_sim.core.parameters.PLAYER`; ``--help`` lists them): the file's
``player:`` section or ``-p``; the run parameters of the ``/**`` section are tolerated.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Sequence

from ride_sim.wire import topics as itf
from ride_sim.core.parameters import PLAYER, check_value
from ride_sim.bagio import BagReader
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.ros import runtime
from ride_sim.ros.qos import LATCHED_QOS, STREAM_QOS

SUMMARY = """\
Republish a rosbag2 bag's topics with their original timing (scaled by rate_factor), as the exact bytes
recorded, and exit at the end of the bag. Refuses (exit 2) a ROS domain where a live ride_sim run is."""

PLANT_NODE = "plant"


class LiveRunError(ConfigError):
    """The domain has a live run (or another publisher on a topic to play)."""


def _isolate(domain_id: int | None) -> int:
    """Localhost discovery in ``domain_id`` (default ROS_DOMAIN_ID, else 0), set before rclpy starts."""
    from ride_sim.ros.domains import choose_domain, isolated_ros_env

    env = isolated_ros_env(domain_id=choose_domain(domain_id, default=0).domain_id)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")})
    for name in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_LOCALHOST_ONLY"):
        os.environ.pop(name, None)
    return int(env["ROS_DOMAIN_ID"])


def played_name(bag_topic: str) -> str:
    """The name a bag topic is published under: relative, so in the player's namespace."""
    return bag_topic.lstrip("/")


def live_run(node, topics: Sequence[str], own: Sequence[str] = ()) -> str | None:
    """Why the player's namespace looks like it has a live run, or None.

    Args:
        node: The player node.
        topics: The resolved names it publishes (or would).
        own: The resolved names this node publishes itself (one publisher each, not counted).
    """
    mine = set(own)

    def others(topic: str) -> int:
        return node.count_publishers(topic) - (1 if topic in mine else 0)

    for name, namespace in node.get_node_names_and_namespaces():
        if name == PLANT_NODE and namespace == node.get_namespace():
            return f"a plant node ({namespace.rstrip('/')}/{name}) is running"
    run_config = node.resolve_topic_name(itf.RUN_CONFIG.relative)
    if others(run_config) > 0:
        # (DDS can show an endpoint before the name of its node: then the name is "unknown")
        who = sorted({f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in node.get_publishers_info_by_topic(run_config)
                      if "UNKNOWN" not in i.node_name and i.node_name != node.get_name()})
        return f"{run_config} has another publisher" + (f" ({', '.join(who)})" if who else "")
    for topic in topics:
        if others(topic) > 0:
            return f"{topic} has another publisher"
    return None


def _refuse(domain_id: int, why: str, sent: int = 0) -> LiveRunError:
    when = f"; stopped after {sent} messages" if sent else ""
    return LiveRunError(f"ROS domain {domain_id} has a live run ({why}): refusing to publish into it, where the "
                        f"bag would mix with the run's own{when} (play in another domain)", source="play")


def play(bag: str, *, rate_factor: float = 1.0, topics: Sequence[str] | None = None,
         domain_id: int | None = None, wait_for_subscribers: int = 0, wait_timeout_s: float = 30.0,
         discovery_s: float = 2.0) -> int:
    """``ride-sim play``: play ``bag`` from a node of its own (see the module docstring).

    With ``wait_for_subscribers`` N, start only once every topic has N matched subscribers (a
    message published before a subscriber matched never reaches it); else half a second after
    the publishers exist. Returns the exit code; a refused domain is a :class:`LiveRunError`.
    """
    from rclpy.node import Node

    _check_settings(rate_factor, wait_for_subscribers, wait_timeout_s, discovery_s)
    domain = _isolate(domain_id)
    reader = BagReader(bag)
    try:
        chosen = _choose(reader, topics, bag)
        context, stop, _ = runtime.init([], domain_id=domain, parent_watch=False)
        node = None
        try:
            node = Node("player", context=context)
            return _play(node, context, stop, reader, chosen, domain, rate_factor=rate_factor,
                         wait_for_subscribers=wait_for_subscribers, wait_timeout_s=wait_timeout_s,
                         discovery_s=discovery_s)
        finally:
            stop.restore()
            runtime.shutdown(context, *([node] if node else []))
    finally:
        reader.close()


def _check_settings(rate_factor, wait_for_subscribers, wait_timeout_s, discovery_s) -> None:
    """The playback settings against the parameter table (one line naming a bad one)."""
    given = {"rate_factor": rate_factor, "wait_for_subscribers": wait_for_subscribers,
             "wait_timeout_s": wait_timeout_s, "discovery_s": discovery_s}
    for p in PLAYER:
        if p.name in given:
            check_value(p, given[p.name], "parameter")

def _choose(reader: BagReader, topics: Sequence[str] | None, bag) -> list[str]:
    available = reader.topics
    chosen = [t for t in topics if t] if topics else []
    chosen = chosen or list(available)
    unknown = [t for t in chosen if t not in available]
    if unknown:
        raise ConfigError(f"the bag has no topic '{unknown[0]}' (it has {', '.join(available)})", source=str(bag))
    return chosen


def _play(node, context, stop, reader: BagReader, chosen: list[str], domain: int, *, rate_factor: float,
          wait_for_subscribers: int, wait_timeout_s: float, discovery_s: float) -> int:
    from rclpy.duration import Duration

    log = node.get_logger()
    executor = runtime.make_executor("single", context)
    executor.add_node(node)
    # look at the graph before publishing anything
    refused: list[str] = []
    resolved = [node.resolve_topic_name(played_name(name)) for name in chosen]

    def look() -> bool:
        why = live_run(node, resolved)
        if why:
            refused.append(why)
        return bool(why)

    runtime.spin_until(executor, stop, look, timeout_sec=0.05, deadline_s=discovery_s)
    if refused:
        raise _refuse(domain, refused[0])
    available = reader.topics
    pubs = {}
    for name in chosen:
        cls = runtime.message_class(available[name].msgtype)
        qos = LATCHED_QOS if name == itf.RUN_CONFIG.name or name.endswith("run_config") else STREAM_QOS
        pubs[name] = node.create_publisher(cls, played_name(name), qos)

    def look_again() -> bool:
        why = live_run(node, resolved, own=resolved)
        if why:
            refused.append(why)
        return bool(why)

    if wait_for_subscribers > 0:
        def matched() -> bool:
            return look_again() or all(p.get_subscription_count() >= wait_for_subscribers for p in pubs.values())

        if not runtime.spin_until(executor, stop, matched, timeout_sec=0.01, deadline_s=wait_timeout_s):
            if not stop.requested:
                raise ConfigError(f"not every topic had {wait_for_subscribers} subscriber(s) within {wait_timeout_s:g} s",
                                  source="play", key="wait_for_subscribers")
    else:
        runtime.spin_until(executor, stop, look_again, deadline_s=0.5)
    if refused:
        raise _refuse(domain, refused[0])
    log.info(f"playing {reader.path} ({reader.message_count} messages on {len(chosen)} topics) at {rate_factor:g}x "
             f"in ROS domain {domain}")
    start_wall = time.monotonic()
    next_look = start_wall + 0.5
    first_ns = None
    last_ns = None
    sent = 0
    for msg in reader.raw_messages(chosen):
        if stop.requested:
            break
        if first_ns is None:
            first_ns = msg.timestamp_ns
        # a bag from another tool may mix time bases: never wait more than 1 s for a jump
        if last_ns is not None and msg.timestamp_ns - last_ns > 1_000_000_000:
            first_ns += msg.timestamp_ns - last_ns - 1_000_000_000
        last_ns = msg.timestamp_ns
        due = start_wall + (msg.timestamp_ns - first_ns) * 1e-9 / rate_factor
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.monotonic()
        if now >= next_look:
            next_look = now + 0.5
            if look_again():
                raise _refuse(domain, refused[0], sent)
        runtime.publish(pubs[msg.topic], bytes(msg.data))
        sent += 1
    # the last messages must reach the subscribers before the publishers go (a busy subscriber
    # may take a while: wait_timeout_s)
    acked = all([p.wait_for_all_acked(Duration(seconds=wait_timeout_s)) for p in pubs.values()]) \
        if not stop.requested else False
    print(json.dumps({"node": "player", "bag": str(reader.path), "published": sent, "acknowledged": acked,
                      "stopped_by": stop.signal_name}), flush=True)
    if not stop.requested:
        log.info(f"played {sent} messages")
    return 0 if not stop.requested else 130


def usage() -> str:
    from ride_sim.ros.params import usage as node_usage

    return node_usage("player", SUMMARY, PLAYER, run=False) + (
        "\nThe run parameters of the file's '/**:' section (model, road, rate_hz, ...) are accepted and not used.")


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run ride_sim player --ros-args -p bag:=BAG [-p rate_factor:=2.0]``."""
    from rclpy.node import Node
    from rclpy.utilities import remove_ros_args

    from ride_sim.ros import params as node_params

    argv = list(sys.argv if args is None else args)
    if runtime.wants_help(argv):
        print(usage())
        return 0
    extra = remove_ros_args(args=argv)[1:]
    if extra:
        print(f"player: error: unexpected argument '{extra[0]}' (give the bag as -p bag:=BAG after --ros-args; "
              "see --help)", file=sys.stderr, flush=True)
        return 2
    node = None
    context = stop = reader = None
    try:
        domain = _isolate(None)
        context, stop, _ = runtime.init(argv, domain_id=domain)
        with runtime.middleware_watchdog(runtime.STARTUP_WATCHDOG_S):
            node = Node("player", context=context, automatically_declare_parameters_from_overrides=False)
            node_params.lock_use_sim_time(node)
            values = node_params.declare(node, PLAYER)
            node_params.refuse_unknown_parameters(node, [p.name for p in PLAYER])
            if not values["bag"]:
                raise ConfigError("missing (give -p bag:=BAG)", source="parameter", key="bag")
            _check_settings(values["rate_factor"], values["wait_for_subscribers"], values["wait_timeout_s"],
                            values["discovery_s"])
            reader = BagReader(values["bag"])
            chosen = _choose(reader, values["topics"], values["bag"])
        return _play(node, context, stop, reader, chosen, domain, rate_factor=values["rate_factor"],
                     wait_for_subscribers=values["wait_for_subscribers"], wait_timeout_s=values["wait_timeout_s"],
                     discovery_s=values["discovery_s"])
    except ConfigError as exc:
        print(f"player: error: {one_line(exc)}", file=sys.stderr, flush=True)
        return 2
    except runtime.PublishTimeout as exc:
        print(f"player: error: {one_line(exc)}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        if reader is not None:
            reader.close()
        if stop is not None:
            stop.restore()
        if context is not None:
            with runtime.middleware_watchdog(runtime.TEARDOWN_WATCHDOG_S):
                runtime.shutdown(context, *([node] if node else []))


if __name__ == "__main__":
    sys.exit(main())
