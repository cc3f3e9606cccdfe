"""The rosbags type store the bag modules deserialise and hash standard messages with."""

from __future__ import annotations

from functools import lru_cache


def new_typestore():
    """A fresh rosbags ROS 2 Kilted type store (one that types may be registered into)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


@lru_cache(maxsize=1)
def default_typestore():
    """Rosbags' ROS 2 Kilted type store (shared: do not register types into it)."""
    return new_typestore()
