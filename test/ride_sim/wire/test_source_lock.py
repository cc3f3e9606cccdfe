"""ride_sim.wire.source_lock: the first allowed publisher is taken, every other refused (no ROS)."""

from __future__ import annotations

from ride_sim.wire.source_lock import SourceLock


class Names:
    allowed_node = "/plant"

    def __init__(self, nodes):
        self.nodes = nodes

    def allowed(self, gid):
        return gid is None or self.nodes.get(gid) == self.allowed_node

    def resolve(self, gid):
        return self.nodes.get(gid, "an unknown node")


def test_the_first_allowed_publisher_locks_and_others_are_refused_with_a_reason():
    lock = SourceLock(Names({b"p": "/plant", b"q": "/plant", b"f": "/forger"}))
    assert "not from the plant (/plant)" in lock.refusal(b"f")
    assert lock.refusal(b"p") is None and not lock.is_source(b"p")
    assert lock.lock(b"p") == "/plant" and lock.is_source(b"p") and lock.name == "/plant"
    assert "second sensor publisher" in lock.refusal(b"q") and "/plant only" in lock.refusal(b"q")


def test_a_message_without_message_info_locks_as_unknown():
    lock = SourceLock(Names({}))
    assert lock.refusal(None) is None and lock.lock(None) == "unknown" and lock.is_source(None)
