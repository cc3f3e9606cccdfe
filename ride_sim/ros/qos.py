"""The QoS profiles every ride_sim node uses, so publishers and subscribers always match.

* :data:`STREAM_QOS` - reliable, volatile, KEEP_ALL: lockstep streams (state, command, road) and
  everything the recorder subscribes to. With reliable KEEP_LAST N a burst faster than the reader
  loses messages silently as soon as the reader is N behind, whichever side keeps only N
  (bench/DESIGN_NOTES.md, "Figures behind constants in the code"). With KEEP_ALL on both sides
  nothing is lost: the writer blocks until the reader catches up (back-pressure), and after Fast
  DDS's max_blocking_time (100 ms) ``publish`` raises ``RCLError: cannot publish data`` for that one
  message; :func:`ride_sim.ros.runtime.publish` retries it. At lockstep rates (a few thousand per
  second) neither ever happens.
* :data:`PEER_STREAM_QOS` - reliable, volatile, keep-last :data:`PEER_STREAM_DEPTH`: the
  streams that nodes outside the recorder read (/ride_sim/sensors, /clock). A KEEP_ALL writer
  waits for every reliable reader, so one controller or road node that hangs or is killed
  (a dead reader stays matched until its lease runs out) would block the plant itself; a
  keep-last writer drops its oldest sample for a reader that far behind instead, and never
  blocks. The recorder, a reliable reader that keeps up, still gets every message (the run
  checks the counts).
* :func:`loop_stream_qos` - the controller's and the road's writers: keep-all in lockstep,
  keep-last :data:`PEER_STREAM_DEPTH` in realtime (a starved recorder must not hold the loop).
* :data:`LATCHED_QOS` - reliable, transient-local, keep-last 1: the run configuration. A late
  joiner (the recorder, a controller started later) still receives the last message. A
  transient-local subscriber only matches a transient-local publisher, so subscribe to the
  configuration topic with this profile too.

A reliable subscriber does not match a best-effort publisher: every ride_sim publisher uses
these profiles. :func:`to_rosbags_qos` converts a profile for the bag metadata
(``offered_qos_profiles``), so a player can re-offer the same QoS.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def stream_qos(depth: int | None = None) -> QoSProfile:
    """Reliable, volatile, KEEP_ALL (``depth=None``) or keep-last ``depth``."""
    if depth is None:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """Reliable, transient-local, keep-last 1 (the last message reaches late joiners)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def controller_input_qos(depth: int) -> QoSProfile:
    """What the controller subscribes to the sensors with: best effort, keep-last ``depth``.

    A reliable writer waits for every reliable reader to acknowledge before it frees its
    history; a hung controller with a reliable reader would fill the plant's history and block
    the plant itself, and the watchdog could never act. Matched with the plant's reliable writer,
    a best-effort reader is served without holding the writer back. In lockstep only one sample
    is in flight per step, so nothing is dropped in practice; if one were, the watchdog covers it.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


PEER_STREAM_DEPTH = 10_000  # ten seconds of a 1 kHz loop


STREAM_QOS = stream_qos()
PEER_STREAM_QOS = stream_qos(PEER_STREAM_DEPTH)
LATCHED_QOS = latched_qos()


def loop_stream_qos(mode: str) -> QoSProfile:
    """The writer QoS of a loop node's own stream (the controller's commands, the road's samples).

    Lockstep: :data:`STREAM_QOS` (keep-all): a recorder that falls behind slows the loop and
    loses nothing. Realtime: :data:`PEER_STREAM_QOS` (keep-last 10,000), because there a writer
    held back by a starved recorder breaks the loop's timing, and a publish blocked for 10 s ends
    the node (bench/DESIGN_NOTES.md, "Realtime: the 2 kHz loop and the runs that did not
    complete"). A recorder that falls more than
    10,000 messages behind then misses some; the run compares each node's published counts with
    the bag's and reports it. Both match a reader with either profile.
    """
    return PEER_STREAM_QOS if mode == "realtime" else STREAM_QOS


#: How many messages of a per-step topic the recorder's best-effort reader keeps (realtime): as
#: many as the transport queues for a recorder that did not run (ride_sim's Fast DDS profile, about
#: 15 s of a 1 kHz loop), which it delivers at once when the recorder runs again.
RECORDER_REALTIME_DEPTH = 30_000


def recorder_qos(mode: str, *, latched: bool = False, per_step: bool = False) -> QoSProfile:
    """What the recorder subscribes to a topic with.

    Latched topics: :data:`LATCHED_QOS`. Lockstep: :data:`STREAM_QOS` (reliable keep-all: nothing
    is lost; a slow recorder slows the loop). Realtime, a topic with a message a step (the sensors
    and the commands): best effort, keep-last :data:`RECORDER_REALTIME_DEPTH`. A reliable reader
    that stopped (SIGSTOP, a starved process) has its writers' histories to catch up on when it
    runs again: it asks for thousands of samples at once, and the plant's and controller's
    middleware threads resend them for seconds, at the loop's own priority, while the loop runs
    late (bench/DESIGN_NOTES.md, "A stopped recorder and the realtime loop"). While it does not
    run, its samples wait in the transport's queues, which ride_sim's Fast DDS profile makes deep
    enough for a few seconds (:func:`ride_sim.ros.domains.fastdds_profile`); what a best-effort
    recorder misses beyond that is lost; the run compares the nodes' published counts with the
    bag's and reports it.
    """
    if latched:
        return LATCHED_QOS
    if mode == "realtime" and per_step:
        return controller_input_qos(RECORDER_REALTIME_DEPTH)
    return STREAM_QOS


def describe(profile: QoSProfile) -> str:
    """A profile in a few words (for start-up messages and docs)."""
    history = "keep-all" if profile.history == HistoryPolicy.KEEP_ALL else f"keep-last {profile.depth}"
    return f"{profile.reliability.name.lower().replace('_', ' ')}, {profile.durability.name.lower().replace('_', ' ')}, {history}"


def to_rosbags_qos(profile: QoSProfile):
    """The same profile as a ``rosbags.interfaces.Qos`` (for bag metadata)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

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
