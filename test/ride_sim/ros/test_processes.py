"""ride_sim.ros.domains and ride_sim.ros.processes: isolated domains, command lines, and processes that never outlive a run.

The children here are small Python programs (no rclpy); the interrupted-parent tests, whose
children include a real recorder node, are in test/ros/ride_sim/ros/test_processes.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from process_checks import alive, wait_gone

from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import DOMAIN_MAX, DOMAIN_MIN, check_isolated, isolate_this_process, isolated_ros_env, reserve_domain
from ride_sim.ros.processes import NodeProcess, ProcessGroup, format_param, module_command, ros_args

ROOT = Path(__file__).resolve().parents[3]


def test_isolated_env_keeps_dds_on_this_machine():
    base = {"PATH": "/usr/bin", "ROS_STATIC_PEERS": "192.0.2.1", "ROS_LOCALHOST_ONLY": "0",
            "ROS_DISCOVERY_SERVER": "192.0.2.1:11811", "FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml",
            "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "ROS_DOMAIN_ID": "0"}
    env = isolated_ros_env(base)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert DOMAIN_MIN <= int(env["ROS_DOMAIN_ID"]) <= DOMAIN_MAX
    for gone in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER"):
        assert gone not in env
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] != "/x.xml"  # ride_sim's own (test_domains.py)
    assert env["PATH"] == "/usr/bin" and base["ROS_STATIC_PEERS"] == "192.0.2.1"  # base untouched
    assert isolated_ros_env(base)["ROS_DOMAIN_ID"] == env["ROS_DOMAIN_ID"]  # one per process
    assert isolated_ros_env(base, domain_id=77)["ROS_DOMAIN_ID"] == "77"
    with pytest.raises(ConfigError, match=r"domain_id: must be a whole number in 0\.\.232"):
        isolated_ros_env(base, domain_id=300)
    check_isolated(env)
    with pytest.raises(ConfigError, match="not isolated"):
        check_isolated({"ROS_DOMAIN_ID": "3"})
    with pytest.raises(ConfigError, match="not isolated"):
        NodeProcess("x", ["true"], env={"PATH": "/usr/bin"})


@pytest.fixture
def no_dds_probe(monkeypatch):
    """Lock logic alone: other tests' live DDS participants must not make domains look busy."""
    from ride_sim.ros import domains

    monkeypatch.setattr(domains, "_domain_looks_busy", lambda domain_id: False)


def test_isolate_this_process_sets_os_environ(monkeypatch):
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.1")
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)  # restored afterwards
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    domain = isolate_this_process(domain_id=42)
    assert domain == 42 and os.environ["ROS_DOMAIN_ID"] == "42"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_STATIC_PEERS" not in os.environ
    check_isolated(os.environ)


def test_reserved_domains_differ_and_are_released(tmp_path, no_dds_probe):
    a = reserve_domain(50, lock_dir=tmp_path)
    b = reserve_domain(50, lock_dir=tmp_path)
    assert a.domain_id == 50 and b.domain_id != 50
    a.release()
    with reserve_domain(50, lock_dir=tmp_path) as c:
        assert c.domain_id == 50
    b.release()


HOLDER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r})
    from ride_sim.ros.domains import reserve_domain
    lease = reserve_domain(20, lock_dir={lock_dir!r})
    print(lease.domain_id, flush=True)
    time.sleep(30)
""")


def test_a_domain_in_use_by_any_dds_participant_is_skipped(tmp_path):
    import socket

    probe = reserve_domain(lock_dir=tmp_path)
    domain = probe.domain_id
    probe.release()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("0.0.0.0", 7400 + 250 * domain + 10))  # what a participant in that domain binds
        with reserve_domain(domain, lock_dir=tmp_path) as lease:
            assert lease.domain_id != domain
    finally:
        sock.close()


def test_concurrent_processes_get_distinct_domains(tmp_path, no_dds_probe):
    """What parallel pytest-xdist workers do: each process reserves while the others hold."""
    code = HOLDER.format(root=str(ROOT), lock_dir=str(tmp_path))
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(4)]
    try:
        domains = [int(p.stdout.readline()) for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert len(set(domains)) == 4, domains
    # The holders are dead: the kernel dropped their locks.
    with reserve_domain(domains[0], lock_dir=tmp_path) as lease:
        assert lease.domain_id == domains[0]


def test_one_process_moves_to_another_domain_for_each_run(tmp_path, no_dds_probe):
    """A long-lived process (a test worker) reserving, releasing and reserving again gets a new
    domain each time, so one run's killed participants' shared memory is not in the next one's."""
    seen = []
    for _ in range(5):
        with reserve_domain(lock_dir=tmp_path) as lease:
            seen.append(lease.domain_id)
    assert len(set(seen)) == 5, seen


def test_parameters_on_the_command_line():
    assert format_param(True) == "true" and format_param(3) == "3"
    assert format_param(2.0) == "2.0" and format_param(1e-9) == "1e-09" and format_param(float("inf")) == ".inf"
    assert format_param("it's") == "'it''s'"
    assert format_param(["/a|std_msgs/msg/Float64", "/b|x/msg/Y|latched"]) == \
        "['/a|std_msgs/msg/Float64', '/b|x/msg/Y|latched']"
    assert ros_args({"bag": "out/x", "rate_hz": 1000.0}, node_name="rec", remaps={"/a": "/b"}) == [
        "--ros-args", "-r", "__node:=rec", "-r", "/a:=/b", "-p", "bag:='out/x'", "-p", "rate_hz:=1000.0"]
    assert module_command("ride_sim.ros.recorder", {"n": 1})[1:] == [
        "-m", "ride_sim.ros.recorder", "--ros-args", "-p", "n:=1"]
    with pytest.raises(ConfigError):
        format_param([])
    with pytest.raises(ConfigError):
        format_param({"a": 1})


def py(code: str) -> list[str]:
    return [sys.executable, "-c", textwrap.dedent(code)]


READY = "print('ready', flush=True)\n"


def wait_ready(proc: NodeProcess, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while "ready" not in proc.stdout_tail():
        assert proc.running, proc.stderr_tail()
        assert time.monotonic() < deadline, "child never got ready"
        time.sleep(0.02)


def test_stop_escalates_sigint_sigterm_sigkill_and_keeps_stderr():
    # (timeouts a busy machine meets: a Python child takes a while to unwind and exit)
    with ProcessGroup(sigint_timeout_s=3.0, sigterm_timeout_s=1.0) as group:
        polite = group.start("polite", py("""
            import sys, time
            try:
                print('ready', flush=True); time.sleep(60)
            except KeyboardInterrupt:
                print('bye from polite', file=sys.stderr); sys.exit(0)
        """))
        deaf = group.start("deaf", py("""
            import signal, time
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            print('ready', flush=True); time.sleep(60)
        """))
        stubborn = group.start("stubborn", py("""
            import signal, time
            signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN)
            print('ready', flush=True); time.sleep(60)
        """))
        for proc in (polite, deaf, stubborn):
            wait_ready(proc)
        assert group.domain_id == int(polite.env["ROS_DOMAIN_ID"])
        start = time.monotonic()
        results = group.stop()
        took = time.monotonic() - start
    assert results["polite"].returncode == 0 and results["polite"].stopped_with == "SIGINT"
    assert "bye from polite" in results["polite"].stderr_tail and results["polite"].ok
    assert results["deaf"].returncode == -signal.SIGTERM and results["deaf"].stopped_with == "SIGTERM"
    assert results["stubborn"].returncode == -signal.SIGKILL and results["stubborn"].stopped_with == "SIGKILL"
    assert not results["stubborn"].ok and "SIGKILL" in results["stubborn"].describe()
    assert took < 11.0  # stopped together (3 + 1 s and the kill), not one after the other (12 s)
    assert not any(alive(r.pid) for r in results.values())


def test_wait_failure_and_leftover_group_members():
    with ProcessGroup() as group:
        fails = group.start("fails", py("import sys; print('bad input', file=sys.stderr); sys.exit(2)"))
        result = fails.wait(timeout_s=10)
        assert result.returncode == 2 and "bad input" in result.stderr_tail and result.stopped_with is None
        assert [r.name for r in group.failed()] == ["fails"]
        with pytest.raises(Exception, match="exit code 2"):
            group.check()
        # A leader that leaves a child behind in its process group: the child is killed too.
        leader = group.start("leader", py("""
            import subprocess, sys, signal
            child = subprocess.Popen([sys.executable, '-c',
                'import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                'signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(60)'])
            print('ready', child.pid, flush=True)
        """))
        leader.wait(timeout_s=10)
        orphan = int(leader.result.stdout_tail.split()[-1])
        assert wait_gone([orphan], 5.0) == []
        sleeper = group.start("sleeper", py("import time; time.sleep(60)"))
        with pytest.raises(TimeoutError, match="sleeper"):
            group.wait(["sleeper"], timeout_s=0.2)
        assert sleeper.running
    assert not alive(sleeper.pid)

