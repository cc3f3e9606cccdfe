"""The QoS profiles every ride_sim node uses, so publishers and subscribers always match.

* :data:`STREAM_QOS` - reliable, volatile, keep-last :data:`STREAM_DEPTH`: lockstep streams
  (state, command, road) and anything recorded. Reliable delivery with a history deep enough that
  a subscriber briefly busier than the stream never loses a sample. A reliable subscriber does
  not match a best-effort publisher: every ride_sim publisher uses this profile.
* :data:`LATCHED_QOS` - reliable, transient-local, keep-last 1: the run configuration. A late
  joiner (the recorder, a controller started later) still receives the last message. A
  transient-local subscriber only matches a transient-local publisher, so subscribe to the
  configuration topic with this profile too.

:func:`to_rosbags_qos` converts a profile for the bag metadata (``offered_qos_profiles``), so a
player can re-offer the same QoS.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: History depth of stream topics. At 1 kHz this is one second of slack for a slow reader.
STREAM_DEPTH = 1000


def stream_qos(depth: int = STREAM_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """Reliable, transient-local, keep-last 1 (the last message reaches late joiners)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


STREAM_QOS = stream_qos()
LATCHED_QOS = latched_qos()


def to_rosbags_qos(profile: QoSProfile):
    """The same profile as a ``rosbags.interfaces.Qos`` (for bag metadata)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def time_of(duration) -> QosTime:
        ns = duration.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=time_of(profile.deadline),
        lifespan=time_of(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=time_of(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )
