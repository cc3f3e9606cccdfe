"""``ride-sim play BAG``: republish a bag's topics with their original timing.

Messages are published as the exact bytes recorded (``publish`` of serialized data), at the
bag's time stamps scaled by ``rate_factor`` (2 = twice as fast), in a ROS domain of the caller's
(ROS_DOMAIN_ID; discovery stays on this machine). Latched topics (the run configuration) are
re-offered transient-local. Other tools or a new controller can listen.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Sequence

from ..bags import BagReader
from ..errors import ConfigError, one_line
from . import runtime
from .qos import LATCHED_QOS, STREAM_QOS


def play(bag: str, *, rate_factor: float = 1.0, topics: Sequence[str] | None = None,
         domain_id: int | None = None, wait_for_subscribers: int = 0, wait_timeout_s: float = 30.0) -> int:
    """Play ``bag``. With ``wait_for_subscribers`` N, start only once every topic has N matched
    subscribers (a message published before a subscriber matched never reaches it); else after
    0.5 s for discovery."""
    import os

    from rclpy.node import Node

    from .environment import isolated_ros_env

    env = isolated_ros_env(domain_id=domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")})
    reader = BagReader(bag)
    available = reader.topics
    chosen = list(topics) if topics else list(available)
    unknown = [t for t in chosen if t not in available]
    if unknown:
        raise ConfigError(f"the bag has no topic '{unknown[0]}' (it has {', '.join(available)})", source=str(bag))
    context, stop, _ = runtime.init([], domain_id=int(env["ROS_DOMAIN_ID"]), parent_watch=False)
    node = None
    sent = 0
    try:
        node = Node("player", context=context)
        pubs = {}
        for name in chosen:
            cls = runtime.message_class(available[name].msgtype)
            qos = LATCHED_QOS if name.endswith("run_config") else STREAM_QOS
            pubs[name] = node.create_publisher(cls, name, qos)
        executor = runtime.make_executor("single", context)
        executor.add_node(node)
        if wait_for_subscribers > 0:
            def matched() -> bool:
                return all(p.get_subscription_count() >= wait_for_subscribers for p in pubs.values())

            if not runtime.spin_until(executor, stop, matched, timeout_sec=0.01, deadline_s=wait_timeout_s):
                raise ConfigError(f"not every topic had {wait_for_subscribers} subscriber(s) within {wait_timeout_s:g} s",
                                  source="play", key="--wait-for-subscribers")
        else:
            runtime.spin_until(executor, stop, deadline_s=0.5)
        start_wall = time.monotonic()
        first_ns = None
        last_ns = None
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
            pubs[msg.topic].publish(bytes(msg.data))
            sent += 1
        print(json.dumps({"node": "player", "published": sent, "stopped_by": stop.signal_name}), flush=True)
        return 0 if not stop.requested else 130
    finally:
        reader.close()
        stop.restore()
        runtime.shutdown(context, *([node] if node else []))


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run ride_sim player BAG [RATE_FACTOR]``."""
    argv = list(sys.argv[1:] if args is None else args)
    from rclpy.utilities import remove_ros_args

    rest = remove_ros_args(args=["player", *argv])[1:]
    if not rest:
        print("player: error: usage: player BAG [RATE_FACTOR]", file=sys.stderr)
        return 2
    try:
        return play(rest[0], rate_factor=float(rest[1]) if len(rest) > 1 else 1.0)
    except (ConfigError, ValueError) as exc:
        print(f"player: error: {one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
