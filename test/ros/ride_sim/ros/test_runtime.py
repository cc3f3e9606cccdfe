"""ride_sim.ros.runtime: publish retries, and what a node's main does with a publish that cannot go out."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from ride_sim.ros import runtime
from ride_sim.ros.domains import isolated_ros_env

pytestmark = pytest.mark.ros


class BlockedPublisher:
    """Stands for a KEEP_ALL reliable writer whose reader does not take messages."""

    topic_name = "/ride_sim/blocked"

    def __init__(self, succeed_after: int | None = None):
        self.calls = 0
        self.succeed_after = succeed_after

    def publish(self, msg) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self.calls += 1
        if self.succeed_after is None or self.calls <= self.succeed_after:
            raise rclpy_implementation.RCLError("cannot publish data")


def test_publish_retries_until_the_reader_takes_it():
    pub = BlockedPublisher(succeed_after=3)
    runtime.publish(pub, b"x", timeout_s=5.0)
    assert pub.calls == 4


def test_publish_gives_up_after_the_timeout_naming_the_topic():
    pub = BlockedPublisher()
    t0 = time.monotonic()
    with pytest.raises(runtime.PublishTimeout, match="/ride_sim/blocked") as err:
        runtime.publish(pub, b"x", timeout_s=0.05)
    assert isinstance(err.value, TimeoutError)
    assert 0.05 <= time.monotonic() - t0 < 60.0  # gave up, not hung (the bound is for a loaded machine)


def test_node_main_ends_a_node_whose_publish_times_out_with_one_line_and_exit_1():
    code = textwrap.dedent("""
        import sys
        from types import SimpleNamespace
        from rclpy.node import Node
        from ride_sim.ros import runtime

        def make(context):
            node = Node("blocked_node", context=context)
            node.config = SimpleNamespace(executor="events")
            return node

        def body(node, executor, stop):
            raise runtime.PublishTimeout("could not publish on /x for 10 s (a reliable subscriber is not taking messages)")

        sys.exit(runtime.node_main("blocked", make, body, ["blocked"]))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                          env=isolated_ros_env())
    assert proc.returncode == 1, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines == ["blocked: error: could not publish on /x for 10 s (a reliable subscriber is not taking messages)"]


@pytest.mark.parametrize("phase", ["startup", "teardown"])
def test_node_main_ends_a_process_stuck_in_the_middleware_holding_the_gil(phase):
    # what a Fast DDS deadlock does to a node (eProsima/Fast-DDS#6502): a call into the
    # middleware that never returns, with the GIL held (a libc sleep through ctypes.PyDLL here), so
    # that no Python thread or signal handler runs any more. The watchdog (a C thread) still ends it.
    code = textwrap.dedent(f"""
        import ctypes, sys
        from types import SimpleNamespace
        from rclpy.node import Node
        from ride_sim.ros import runtime

        def hang(*args):
            ctypes.PyDLL(None).sleep(120)

        # only the phase under test gets a short watchdog (building a node on a loaded machine
        # can take a second), and the hang comes first in it
        if "{phase}" == "startup":
            runtime.STARTUP_WATCHDOG_S = 1.0
        else:
            runtime.TEARDOWN_WATCHDOG_S = 1.0
            runtime.shutdown = hang

        def make(context):
            if "{phase}" == "startup":
                hang()
            node = Node("stuck_node", context=context)
            node.config = SimpleNamespace(executor="events")
            return node

        def body(node, executor, stop):
            print("body done", flush=True)
            return 0

        sys.exit(runtime.node_main("stuck", make, body, ["stuck"]))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100,
                          env=isolated_ros_env())  # (the hang alone would last 120 s)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith("Timeout (0:00:01)!"), proc.stderr
    assert "in hang" in proc.stderr  # the stack says where it was stuck
    assert ("body done" in proc.stdout) == (phase == "teardown")


def test_realtime_priority_covers_every_thread_and_the_threads_started_later():
    code = textwrap.dedent("""
        import json, os, threading, time
        from ride_sim.ros import runtime

        stop = threading.Event()
        early = threading.Thread(target=stop.wait, daemon=True)
        early.start()  # stands for a middleware thread that exists before
        why = runtime.realtime_priority(7)
        late = threading.Thread(target=stop.wait, daemon=True)
        late.start()  # started afterwards by a thread that is now FIFO: inherits it
        time.sleep(0.05)
        policies = {tid: [os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority]
                    for tid in os.listdir("/proc/self/task")}
        print(json.dumps({"why": why, "policies": policies, "fifo": os.SCHED_FIFO}))
        stop.set()
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    import json

    result = json.loads(out.stdout.strip().splitlines()[-1])
    if result["why"] is not None:  # not permitted here (not root): said in one line, nothing changed
        assert "SCHED_FIFO 7 not available" in result["why"]
        return
    assert len(result["policies"]) >= 3
    assert all(p == [result["fifo"], 7] for p in result["policies"].values()), result["policies"]


def test_a_guarded_callback_that_cannot_publish_stops_the_node_with_one_line():
    # the EventsExecutor would log an exception out of a callback as FATAL, with its stack
    code = textwrap.dedent("""
        import sys
        from types import SimpleNamespace
        from rclpy.node import Node
        from ride_sim.ros import runtime

        calls = []

        def make(context):
            node = Node("blocked_node", context=context)
            node.config = SimpleNamespace(executor="events")

            def tick():
                calls.append(1)
                raise runtime.PublishTimeout("could not publish on /y for 10 s (a reliable subscriber is not taking messages)")

            node.create_timer(0.01, runtime.guarded(tick))
            return node

        def body(node, executor, stop):
            runtime.spin_until(executor, stop, timeout_sec=0.02, deadline_s=20.0)
            print("stopped by", stop.signal_name, "after", len(calls), "call(s)")
            return 0

        sys.exit(runtime.node_main("blocked", make, body, ["blocked"]))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                          env=isolated_ros_env())
    assert proc.returncode == 1, proc.stderr
    assert [ln for ln in proc.stderr.splitlines() if ln.strip()] == [
        "blocked: error: could not publish on /y for 10 s (a reliable subscriber is not taking messages)"]
    assert "stopped by publish timeout after 1 call(s)" in proc.stdout


def test_info_inbox_takes_messages_with_their_publisher_gid_in_the_calling_thread():
    # two publishers on one topic (two nodes): every message arrives once, with the GID of the
    # publisher that sent it (five per GID), handled in the thread that took it
    code = textwrap.dedent("""
        import json, threading, time
        from rclpy.node import Node
        from std_msgs.msg import String
        from ride_sim.ros import runtime
        from ride_sim.ros.qos import STREAM_QOS

        context, stop, _ = runtime.init(["x"], parent_watch=False)
        reader = Node("reader", context=context)
        got = []
        inbox = runtime.InfoInbox(reader)
        sub = inbox.subscribe(String, "/inbox_test", STREAM_QOS,
                              lambda raw, info: got.append((bytes(info["publisher_gid"]["data"])[:16].hex(), raw,
                                                            threading.current_thread() is threading.main_thread())))
        writers = [Node(f"writer{i}", context=context) for i in range(2)]
        pubs = [w.create_publisher(String, "/inbox_test", STREAM_QOS) for w in writers]
        end = time.monotonic() + 20
        while sub.get_publisher_count() < 2 or any(p.get_subscription_count() < 1 for p in pubs):
            assert time.monotonic() < end
            time.sleep(0.01)
        idle = inbox.wait(0.05)  # nothing sent yet: times out
        for i in range(5):
            for j, p in enumerate(pubs):
                p.publish(String(data=f"{j}:{i}"))
        while len(got) < 10 and time.monotonic() < end:
            if inbox.wait(0.5):
                inbox.take_all()
        gids = {}
        for gid, raw, main in got:
            assert main
            gids.setdefault(gid, []).append(raw)
        print(json.dumps({"idle": idle, "n": len(got), "per_gid": [len(v) for v in gids.values()],
                          "topic": sub.topic_name}))
        inbox.close()
        runtime.shutdown(context, reader, *writers)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env=isolated_ros_env())
    assert out.returncode == 0, out.stderr
    import json

    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == {"idle": False, "n": 10, "per_gid": [5, 5], "topic": "/inbox_test"}


def test_freeze_startup_objects_hides_them_from_the_collector_and_keeps_it_on():
    import gc

    from ride_sim.ros.runtime import freeze_startup_objects

    try:
        freeze_startup_objects()
        assert gc.isenabled()
        assert gc.get_freeze_count() > 10_000  # the modules imported so far (rclpy, numpy, ...)
        assert len(gc.get_objects(generation=2)) < gc.get_freeze_count() / 10
    finally:
        gc.unfreeze()
