"""What every ride_sim node's ``main`` does: init rclpy, pick an executor, spin until stopped.

rclpy's own SIGINT handler shuts the context down at once, so a node could not drain its
queues or finalise a bag afterwards. Nodes here init rclpy without signal handlers and install
:class:`StopFlag` instead: SIGINT/SIGTERM only set a flag that the spin loop checks every
``timeout_sec`` (0.1 s), then the node finishes its work and shuts down itself.

EventsExecutor trap: its ``spin()`` and ``spin_once()`` without a timeout keep
one core at 100 % and ignore signals; always spin it with ``spin_once(timeout_sec=...)``.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import threading
import time
from collections.abc import Callable, Sequence
from importlib import import_module
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ride_sim.core.errors import ConfigError
from ride_sim.ros.processes import die_with_parent

EXECUTORS = ("events", "single")


#: Signals after which a node no longer waits for the recorder to confirm what it published.
PROMPT_EXIT_SIGNALS = ("SIGTERM", "SIGKILL")


class StopFlag:
    """Set by SIGINT/SIGTERM (installed from the main thread); ``signal_name`` tells which."""

    def __init__(self, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)):
        self.requested = False
        self.signal_name: str | None = None
        self._event = threading.Event()
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in signals:
                self._previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame) -> None:
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: give up waiting
        self.requested = True
        self.signal_name = signal.Signals(signum).name
        self._event.set()

    def set(self, reason: str = "requested") -> None:
        self.requested = True
        self.signal_name = self.signal_name or reason
        self._event.set()

    def restore(self) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous.clear()

    def __bool__(self) -> bool:
        return self.requested


_current_stop: StopFlag | None = None  # the process's stop flag (one node per process)
_fatal: list[str] = []  # why a guarded callback gave up (see guarded)


def guarded(callback: Callable[..., Any]) -> Callable[..., Any]:
    """``callback`` for a subscription or timer, made to end the node cleanly when it cannot publish.

    An exception out of a callback makes rclpy's EventsExecutor log it as FATAL with its stack;
    a :class:`PublishTimeout` instead stops the node: the reason is kept, the stop flag set, later
    calls do nothing, and :func:`node_main` prints the one line and exits 1.
    """
    # wraps: rclpy reads the callback's signature (a timer callback that takes a parameter gets
    # the TimerInfo), and inspect.signature follows __wrapped__ to the callback's own
    @functools.wraps(callback)
    def wrapper(*args):
        if _fatal:
            return None
        try:
            return callback(*args)
        except PublishTimeout as exc:
            from ride_sim.core.errors import one_line

            _fatal.append(one_line(exc))
            if _current_stop is not None:
                _current_stop.set("publish timeout")
            return None

    return wrapper


def init(args: Sequence[str] | None = None, *, domain_id: int | None = None,
         parent_watch: bool = True) -> tuple[Any, StopFlag, list[str]]:
    """``rclpy.init`` without rclpy's signal handlers; returns (context, stop flag, non-ROS args).

    With ``parent_watch`` the process asks the kernel to SIGTERM it when its parent dies.
    """
    global _current_stop
    if parent_watch:
        die_with_parent(signal.SIGTERM)
    stop = StopFlag()
    _current_stop = stop
    context = Context()
    rclpy.init(args=args, context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    remaining = remove_ros_args(args=list(args) if args is not None else None)
    return context, stop, remaining


def make_executor(kind: str, context) -> Any:
    """``"events"`` (rclpy.experimental.EventsExecutor) or ``"single"`` (SingleThreadedExecutor)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ConfigError(f"unknown executor '{kind}' (choose from {', '.join(EXECUTORS)})",
                      source="parameter", key="executor")


def spin_until(executor, stop: StopFlag, done: Callable[[], bool] | None = None, *,
               timeout_sec: float = 0.1, deadline_s: float | None = None) -> bool:
    """Spin with ``spin_once(timeout_sec)`` until a signal, ``done()`` or the deadline.

    Returns True when ``done()`` became true.
    """
    end = None if deadline_s is None else time.monotonic() + deadline_s
    while not stop.requested:
        if done is not None and done():
            return True
        if end is not None and time.monotonic() >= end:
            return False
        executor.spin_once(timeout_sec=timeout_sec)
    return bool(done is not None and done())


class PublishTimeout(TimeoutError):
    """A reliable KEEP_ALL writer stayed blocked by a reader that does not take messages."""


def _rcl_error() -> type:
    from rclpy.impl.implementation_singleton import rclpy_implementation

    return rclpy_implementation.RCLError


def publish(publisher, msg, *, timeout_s: float = 10.0) -> None:
    """Publish, retrying while a KEEP_ALL reliable writer is blocked by a slow reader.

    Fast DDS gives up after max_blocking_time (100 ms) with ``RCLError: cannot publish data``
    and the message is not sent; this tries again until ``timeout_s``, then raises PublishTimeout.
    (A publish that goes through costs nothing more: it is on the lockstep loop's critical path.)
    """
    deadline = None  # (set at the first refusal: a publish that goes through reads no clock)
    while True:
        try:
            publisher.publish(msg)
            return
        except _rcl_error():
            now = time.monotonic()
            if deadline is None:
                deadline = now + timeout_s
            elif now >= deadline:
                raise PublishTimeout(f"could not publish on {publisher.topic_name} for {timeout_s:g} s "
                                     "(a reliable subscriber is not taking messages)") from None


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type`` (or ``pkg/Type``); one-line error if unknown."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ConfigError(f"message type must look like pkg/msg/Type, got '{msgtype}'", source="parameter")
    pkg, sub, name = parts
    try:
        module = import_module(f"{pkg}.{sub}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ConfigError(f"unknown message type '{msgtype}' (is the {pkg} package installed?)",
                          source="parameter") from None


#: How long building a node (its publishers, subscriptions, parameters) may take, and how long its
#: ROS teardown, before :func:`middleware_watchdog` ends the process.
STARTUP_WATCHDOG_S = 120.0
TEARDOWN_WATCHDOG_S = 60.0


@contextlib.contextmanager
def middleware_watchdog(seconds: float):
    """End the process (exit code 1, the stack of every thread on stderr, headed
    ``Timeout (H:MM:SS)!``) if the block has not finished within ``seconds``.

    For the calls into the middleware that a Fast DDS deadlock can hold for good: creating endpoints
    and destroying them. Its receive thread, removing the writer of a participant that left, waits
    for its event thread, which waits for the discovery mutex the receive thread holds
    (eProsima/Fast-DDS#6502; bench/DESIGN_NOTES.md, "Fast DDS deadlock at node start-up and
    teardown"). rclpy holds the GIL through those calls, so neither a Python thread nor a signal
    handler (Ctrl-C, SIGTERM) runs any more; only SIGKILL ends such a process. This uses
    :mod:`faulthandler`'s watchdog, a C thread that needs no GIL. The block's own timeouts, which
    are shorter, act first whenever the process can still act.
    """
    import faulthandler
    import sys

    armed = seconds > 0 and sys.stderr is not None
    if armed:
        try:
            faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
        except (ValueError, OSError, AttributeError):  # a stderr without a file descriptor (embedded use)
            armed = False
    try:
        yield
    finally:
        if armed:
            faulthandler.cancel_dump_traceback_later()


def shutdown(context, *nodes) -> None:
    """Destroy nodes and shut the context down, ignoring what is already gone."""
    for node in nodes:
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
    try:
        if context.ok():
            rclpy.shutdown(context=context)
    except Exception:  # noqa: BLE001
        pass


def counts_from_status(status) -> dict[str, int]:
    """{topic: count} from a recorder's ``~/status`` message (any object with ``.values``)."""
    return {kv.key: int(kv.value) for kv in status.values if kv.key.startswith("/")}


#: The ~/status value in which the recorder lists the nodes whose run summary it holds (JSON list
#: of fully qualified node names, the ``node`` value of each summary).
SUMMARIES_KEY = "summaries"
#: The value of a ``.../summary`` status that names the node that published it (fully qualified).
NODE_KEY = "node"


def summaries_from_status(status) -> set[str]:
    """The nodes whose summary the recorder holds, from its ``~/status`` message."""
    import json

    for kv in status.values:
        if kv.key == SUMMARIES_KEY:
            try:
                return {str(n) for n in json.loads(kv.value)}
            except (ValueError, TypeError):
                return set()
    return set()


def node_summary(node, name: str, stamp_ns: int, counts: dict[str, int], extra: dict[str, Any] | None = None,
                 *, failed: bool = False):
    """The run summary a node publishes on ride_sim's diagnostics topic when it finishes: a
    DiagnosticArray stamped ``stamp_ns`` (sim time: the end of the run, t_n, as the plant's summary)
    with one status ``name`` (ending in ``/summary``), message ``finished``, values
    ``node`` (its fully qualified name), ``counts`` (JSON: messages published per topic, this one
    included: count it in ``counts`` before calling) and ``extra`` (JSON unless a string). The
    recorder waits until it holds what the counts say (:mod:`ride_sim.ros.recorder`). Its level
    is ERROR when ``failed`` (the node could not do its part: see its ``error``), else OK."""
    import json

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    values = {NODE_KEY: node.get_fully_qualified_name(), "counts": counts, **(extra or {})}
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    level = DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK
    msg.status.append(DiagnosticStatus(level=level, name=name, message="finished",
                                       hardware_id="ride_sim", values=[
                                           KeyValue(key=k, value=v if isinstance(v, str) else json.dumps(v))
                                           for k, v in values.items()]))
    return msg


class RecorderWatch:
    """What the recorder says it has recorded, from its latched ``recorder/status`` (in the
    node's own namespace: each vehicle of a domain has its own recorder).

    A node that is done waits with :meth:`wait` until the recorder holds everything it
    published (and, with ``summary_of``, the summary of that node: on a topic that several
    nodes publish, as the diagnostics, a count alone does not say whose messages are in), then
    exits. (``Publisher.wait_for_all_acked`` also works but can take one heartbeat period,
    about 3 s, even when all has arrived.)
    """

    def __init__(self, node, topic: str = "recorder/status"):
        from diagnostic_msgs.msg import DiagnosticStatus

        from ride_sim.ros.qos import LATCHED_QOS
        self.counts: dict[str, int] = {}
        self.summaries: set[str] = set()
        self.heard = False  # a status came (so a recorder that is no longer there has left)

        def on_status(msg) -> None:
            self.counts = counts_from_status(msg)
            self.summaries = summaries_from_status(msg)
            self.heard = True

        self._sub = node.create_subscription(DiagnosticStatus, topic, on_status, LATCHED_QOS)
        self.topic = self._sub.topic_name  # resolved, for messages

    def has(self, published: dict[str, int], summary_of: str | None = None) -> bool:
        return all(self.counts.get(topic, 0) >= n for topic, n in published.items()) and \
            (summary_of is None or summary_of in self.summaries)

    def wait(self, executor, stop: StopFlag | None, published: dict[str, int], timeout_s: float = 15.0,
             summary_of: str | None = None) -> bool:
        end = time.monotonic() + timeout_s
        while not self.has(published, summary_of):
            if time.monotonic() >= end or (stop is not None and stop.signal_name in PROMPT_EXIT_SIGNALS):
                return False
            if self.heard and self._sub.get_publisher_count() == 0:
                executor.spin_once(timeout_sec=0.02)  # its last status may still be in
                return self.has(published, summary_of)  # the recorder has left: nothing more will come
            executor.spin_once(timeout_sec=0.02)
        return True


def wants_help(argv: Sequence[str]) -> bool:
    """``--help`` or ``-h`` among the arguments before ``--ros-args``."""
    before = list(argv[1:])
    if "--ros-args" in before:
        before = before[: before.index("--ros-args")]
    return "--help" in before or "-h" in before


def node_main(name: str, make_node: Callable[[Any], Any], body: Callable[[Any, Any, StopFlag], int],
              args: Sequence[str] | None = None, usage: str | Callable[[], str] | None = None) -> int:
    """What every ride_sim node's ``main`` does around its own ``body(node, executor, stop)``:
    init rclpy without its signal handlers, build the node, add it to its executor, turn a
    ConfigError into one line and exit code 2, a publication that a reliable reader blocked for
    too long (:class:`PublishTimeout`, in the body or a :func:`guarded` callback) into one line and
    exit code 1, and always shut down."""
    import sys

    from ride_sim.core import blas
    from ride_sim.core.errors import one_line

    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        print(usage() if callable(usage) else (usage or f"usage: ros2 run ride_sim {name} [--ros-args ...]"))
        return 0
    # the node's products are small; OpenBLAS workers spinning after one would take a core from
    # the middleware (see ride_sim.core.blas)
    blas.limit_threads(1)
    context, stop, _ = init(argv)
    node = None
    try:
        with middleware_watchdog(STARTUP_WATCHDOG_S):
            node = make_node(context)
            # a node may choose its executor (the recorder: see RecorderNode.executor_kind)
            executor = make_executor(getattr(node, "executor_kind", node.config.executor), context)
            executor.add_node(node)
        freeze_startup_objects()
        code = int(body(node, executor, stop))
        if _fatal:
            report_error(name, node, _fatal[0])
            return 1
        return code
    except ConfigError as exc:
        report_error(name, node, one_line(exc))
        return 2
    except PublishTimeout as exc:  # a reliable reader stopped taking messages: this node cannot go on
        report_error(name, node, one_line(exc))
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        stop.restore()
        with middleware_watchdog(TEARDOWN_WATCHDOG_S):
            shutdown(context, *([node] if node else []))


def freeze_startup_objects() -> None:
    """Move every object made so far (modules, the node, its model) out of the garbage collector's
    sight (``gc.freeze``), once the node is built and before its loop runs.

    A full collection walks every object the collector tracks, tens of thousands once rclpy, numpy
    and scipy are imported: a pause longer than a realtime tick whenever the loop's own allocations
    set one off (bench/DESIGN_NOTES.md, "Lockstep: where a step's time goes"). Those objects live as
    long as the process, so nothing is lost by not scanning them; what the loop makes is still
    collected.
    """
    import gc

    gc.collect()
    gc.freeze()


def report_error(name: str, node, message: str) -> None:
    """The node's last word: one line ``NAME: error: MESSAGE`` on the console, and the same as an
    ERROR on /rosout (when the node exists), so ROS tools see why it stopped. (The node's logger
    would print a second, differently formatted line on the console.)"""
    import sys

    print(f"{name}: error: {message}", file=sys.stderr, flush=True)
    if node is None:
        return
    try:
        from rcl_interfaces.msg import Log
        from rclpy.qos import DurabilityPolicy, QoSProfile

        pub = node.create_publisher(Log, "/rosout", QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        log = Log(level=Log.ERROR, name=node.get_logger().name, msg=message, file="", function="", line=0)
        log.stamp = node.get_clock().now().to_msg()
        pub.publish(log)
        time.sleep(0.05)  # a moment for a matched /rosout reader to take it
    except Exception:  # noqa: BLE001 - the console line is the one that matters
        pass


def finish_with_summary(node, executor, stop: StopFlag, label: str, status_name: str, stamp_ns: int,
                        counts: dict[str, int], extra: dict[str, Any], *, printed: dict[str, Any],
                        failed: bool = False) -> bool:
    """What a loop node (road, controller) does at its end: publish its run summary
    (:func:`node_summary`), wait for the recorder to confirm it (:func:`deliver`), and print its
    final JSON line ``{"node": label, "counts", "all_delivered", "stopped_by", **printed}``.
    Returns whether everything was delivered."""
    import json

    publish(node.pub_diag, node_summary(node, status_name, stamp_ns, counts, extra, failed=failed))
    delivered = deliver(executor, node.recorder, [node.pub, node.pub_diag], counts,
                        summary_of=node.get_fully_qualified_name())
    print(json.dumps({"node": label, "counts": counts, "all_delivered": delivered,
                      "stopped_by": stop.signal_name, **printed}), flush=True)
    return delivered


def deliver(executor, recorder: RecorderWatch | None, publishers: Sequence[Any], published: dict[str, int],
            timeout_s: float = 15.0, summary_of: str | None = None) -> bool:
    """Before exiting: wait until the recorder holds what was published, and the summary of the
    node ``summary_of`` (its fully qualified name) when given (or, without a recorder, until
    every subscriber acknowledged it).

    SIGINT (Ctrl-C) lets the node end its run and still wait up to ``timeout_s`` for the recorder;
    SIGTERM (at any time, also after a SIGINT) ends that wait at once: the node exits without the
    recorder's confirmation (a recorder that was killed stays in the graph for its DDS lease and
    would hold every node for the whole ``timeout_s``)."""
    if recorder is not None:
        return recorder.wait(executor, _current_stop, published, timeout_s, summary_of=summary_of)
    from rclpy.duration import Duration

    return all([pub.wait_for_all_acked(Duration(seconds=timeout_s)) for pub in publishers])


def realtime_priority(priority: int, *, all_threads: bool = True) -> str | None:
    """Run this process under SCHED_FIFO at ``priority`` (1-99), as real-time loops on hardware
    do; returns why it could not (not root, no such policy) or None. 0 leaves it alone.

    ``all_threads``: every thread of the process, the middleware's too (Fast DDS's receive and
    event threads deliver the messages the loop waits for; at normal priority any other process
    delays them), and threads they start later inherit it. The loop must then never busy-wait
    for long: a SCHED_FIFO thread that does not block starves everything else on its core
    (the kernel's RT throttling leaves others 5 %).
    """
    import os

    if priority <= 0:
        return None
    try:
        param = os.sched_param(int(priority))
        os.sched_setscheduler(0, os.SCHED_FIFO, param)
    except (AttributeError, PermissionError, OSError) as exc:
        return f"SCHED_FIFO {priority} not available ({exc.__class__.__name__}); running at normal priority"
    if all_threads:
        try:
            tids = [int(t) for t in os.listdir("/proc/self/task")]
        except OSError:
            tids = []
        refused = 0
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:  # a thread that ended meanwhile
                pass
            except OSError:
                refused += 1
        if refused:
            return f"SCHED_FIFO {priority} refused for {refused} of {len(tids)} threads; those run at normal priority"
    return None


class InfoInbox:
    """Raw subscriptions whose messages the node takes itself, with their MessageInfo, in its own thread.

    rclpy's EventsExecutor cannot hand a callback its MessageInfo (a two-argument callback fails
    there with "null argument to internal routine"), and the publisher's GID in it is the only
    thing that tells two publishers of one topic apart. These subscriptions are not the
    executor's: the node's loop blocks in :meth:`wait` (an rcl wait set on all of them) and
    :meth:`take_all` takes every message that is in and calls its topic's callback with
    ``(bytes, MessageInfo)``, in the calling thread. Nothing else touches them, so there is no
    thread between the middleware and the loop (a watcher thread handing messages to the
    executor cost a thread wake-up per message).
    """

    def __init__(self, node):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._rclpy = _rclpy
        self._node = node
        self._entries: list[tuple[Any, Any, Callable[[bytes, dict], None]]] = []
        self._wait_set = None
        self.closed = False

    def subscribe(self, msg_type, topic: str, qos, callback: Callable[[bytes, dict], None]) -> "InboxSubscription":
        """A raw subscription to ``topic`` whose messages go to ``callback(bytes, MessageInfo)``."""
        from rclpy.type_support import check_is_valid_msg_type

        check_is_valid_msg_type(msg_type)  # imports its type support
        with self._node.handle:
            handle = self._rclpy.Subscription(self._node.handle, msg_type, topic, qos.get_c_qos_profile(), None)
        self._entries.append((handle, msg_type, callback))
        self._wait_set = None
        return InboxSubscription(handle)

    def wait(self, timeout_s: float) -> bool:
        """Block until a message is in on any of the subscriptions, or ``timeout_s``; True if one is."""
        if self.closed or not self._entries:
            if timeout_s > 0:
                time.sleep(timeout_s)
            return False
        if self._wait_set is None:
            self._wait_set = self._rclpy.WaitSet(len(self._entries), 0, 0, 0, 0, 0, self._node.context.handle)
        wait_set = self._wait_set
        wait_set.clear_entities()
        for handle, _, _ in self._entries:
            wait_set.add_subscription(handle)
        wait_set.wait(max(int(timeout_s * 1e9), 0))
        return bool(wait_set.get_ready_entities("subscription"))

    def take_all(self, limit: int = 1_000_000) -> int:
        """Take every message that is in (at most ``limit``), calling each topic's callback; the
        number taken. An exception in a callback ends the node with one line and exit 1."""
        taken_total = 0
        try:
            progress = True
            while progress and taken_total < limit and not self.closed:
                progress = False
                for handle, msg_type, callback in self._entries:
                    taken = handle.take_message(msg_type, True)
                    if taken is None:
                        continue
                    progress = True
                    taken_total += 1
                    callback(taken[0], taken[1])
        except PublishTimeout:
            raise
        except Exception as exc:  # noqa: BLE001 - one line, exit 1
            from ride_sim.core.errors import one_line

            _fatal.append(f"handling a message: {type(exc).__name__}: {one_line(exc)}")
            if _current_stop is not None:
                _current_stop.set("callback error")
        return taken_total

    def close(self) -> None:
        self.closed = True
        for handle, _, _ in self._entries:
            try:
                handle.destroy_when_not_in_use()
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        self._entries.clear()
        self._wait_set = None


class InboxSubscription:
    """One subscription of an :class:`InfoInbox`: its topic name and publisher count."""

    def __init__(self, handle):
        self.handle = handle
        self.topic_name = handle.get_topic_name()

    def get_publisher_count(self) -> int:
        return self.handle.get_publisher_count()
