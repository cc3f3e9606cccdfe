"""The domain rule shared by ``ride-sim run``, ``play`` and ``sweep report --verify``
(ride_sim.ros.domains.choose_domain), and the Fast DDS profile every node process loads."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from xml.etree import ElementTree

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import (
    FASTDDS_PROFILE_ENV,
    choose_domain,
    fastdds_profile,
    isolated_ros_env,
    recorder_profile_env,
    reserve_domain,
)


@pytest.mark.parametrize("given, env, default, expected", [
    (7, {"ROS_DOMAIN_ID": "12"}, None, (7, "--domain-id")),      # the option wins over the environment
    (0, {}, None, (0, "--domain-id")),                             # 0 is a domain, not "not given"
    (None, {"ROS_DOMAIN_ID": "12"}, None, (12, "ROS_DOMAIN_ID")),  # run: the exported domain
    (None, {"ROS_DOMAIN_ID": "12"}, 0, (12, "ROS_DOMAIN_ID")),     # play: the same
    (None, {"ROS_DOMAIN_ID": " 3 "}, 0, (3, "ROS_DOMAIN_ID")),
    (None, {}, None, (None, "free")),                              # run: a free isolated one
    (None, {"ROS_DOMAIN_ID": ""}, None, (None, "free")),           # set but empty: not set
    (None, {}, 0, (0, "default")),                                 # play: 0
])
def test_the_rule(given, env, default, expected):
    choice = choose_domain(given, default=default, environ=env)
    assert (choice.domain_id, choice.source) == expected
    text = choice.describe()
    assert (str(choice.domain_id) in text) if choice.domain_id is not None else ("free" in text)


def test_the_environment_is_read_when_none_is_given(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "44")
    assert choose_domain(None, default=None).domain_id == 44
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert choose_domain(None, default=None).domain_id is None


@pytest.mark.parametrize("given, env, key", [
    (300, {}, "--domain-id"), (-1, {}, "--domain-id"),
    (None, {"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID"), (None, {"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID"),
    (None, {"ROS_DOMAIN_ID": "-4"}, "ROS_DOMAIN_ID"),
])
def test_bad_domains_name_where_they_came_from(given, env, key):
    with pytest.raises(ConfigError) as info:
        choose_domain(given, default=0, environ=env)
    assert info.value.key == key and "0..232" in str(info.value)


# --------------------------------------------------------------------------------------------
# ride_sim's Fast DDS profile (ride_sim.ros.domains.fastdds_profile)
# --------------------------------------------------------------------------------------------

def _profile_values(path) -> dict[str, int]:
    root = ElementTree.parse(path).getroot()
    ns = {"d": "http://www.eprosima.com"}
    shm = [t for t in root.iterfind(".//d:transport_descriptor", ns)
           if t.findtext("d:type", namespaces=ns) == "SHM"]
    assert len(shm) == 1
    return {tag: int(shm[0].findtext(f"d:{tag}", namespaces=ns, default="1000"))
            for tag in ("segment_size", "port_queue_capacity", "healthy_check_timeout_ms")}


def test_the_recorders_profile_holds_ten_seconds_of_a_1_khz_run():
    values = _profile_values(fastdds_profile({}, recorder=True))
    # a 1 kHz run sends a recorder at most about 2.2 samples a step (sensors, commands, /clock
    # every 10th, state, outputs and road in blocks of 50): 10 s is under 22,000 queued samples,
    # and the plant's segment holds 10 s of its own samples (about 0.8 MB/s at 1 kHz)
    assert values["port_queue_capacity"] >= 10 * 1000 * 2.2
    assert values["segment_size"] >= 10 * 800_000
    # the writers' port watchdog looks once a second: a recorder stopped for 10 s must not look dead
    assert values["healthy_check_timeout_ms"] >= 10_000 + 1000


def test_the_other_nodes_profile_keeps_fast_ddss_dead_reader_check():
    # a node killed and started again reuses its port: the writers must take the dead one's for
    # dead within about a second, or the new process hears nothing for as long
    loop, recorder = _profile_values(fastdds_profile({})), _profile_values(fastdds_profile({}, recorder=True))
    assert loop["healthy_check_timeout_ms"] == 1000
    assert {k: v for k, v in loop.items() if k != "healthy_check_timeout_ms"} == \
        {k: v for k, v in recorder.items() if k != "healthy_check_timeout_ms"}


def test_the_recorder_is_given_its_own_profile_unless_one_is_chosen_for_every_node(tmp_path):
    assert recorder_profile_env({}) == {"FASTDDS_DEFAULT_PROFILES_FILE": str(fastdds_profile({}, recorder=True))}
    assert Path(recorder_profile_env({})["FASTDDS_DEFAULT_PROFILES_FILE"]).name == "fastdds_ride_sim_recorder.xml"
    own = tmp_path / "mine.xml"
    own.write_text("<dds/>")
    assert recorder_profile_env({FASTDDS_PROFILE_ENV: str(own)}) == {}  # isolated_ros_env set that one
    assert recorder_profile_env({FASTDDS_PROFILE_ENV: ""}) == {}  # Fast DDS's defaults for all


def test_node_environments_load_ride_sims_profile_instead_of_the_users(tmp_path):
    base = {"PATH": "/usr/bin", "FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml",
            "FASTRTPS_DEFAULT_PROFILES_FILE": "/y.xml"}
    env = isolated_ros_env(base, domain_id=5)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(fastdds_profile({}))
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env
    assert Path(env["FASTDDS_DEFAULT_PROFILES_FILE"]).name == "fastdds_ride_sim.xml"
    own = tmp_path / "mine.xml"
    own.write_text("<dds/>")
    env = isolated_ros_env({**base, FASTDDS_PROFILE_ENV: str(own)}, domain_id=5)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(own.resolve())
    env = isolated_ros_env({**base, FASTDDS_PROFILE_ENV: ""}, domain_id=5)  # empty: defaults
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in env
    with pytest.raises(ConfigError, match=f"{FASTDDS_PROFILE_ENV}.*no such .* file: '/nope.xml'"):
        isolated_ros_env({**base, FASTDDS_PROFILE_ENV: "/nope.xml"}, domain_id=5)


def test_the_profile_is_found_when_the_config_folder_is_the_users(monkeypatch, tmp_path):
    monkeypatch.setenv("RIDE_SIM_CONFIG_DIR", str(tmp_path))  # a config folder without dds/
    assert fastdds_profile({}).is_file()


_PARTICIPANT = """
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
if sys.argv[1] == "talker":
    pub = node.create_publisher(String, "/ride_sim_interop", 10)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        pub.publish(String(data="hello"))
        rclpy.spin_once(node, timeout_sec=0.05)
else:
    got = []
    node.create_subscription(String, "/ride_sim_interop", lambda m: got.append(m.data), 10)
    end = time.monotonic() + 60
    while not got and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(got[0] if got else "nothing", flush=True)
"""


def _mapped_fastdds_sizes(pid: int) -> dict[str, int]:
    """Sizes of the Fast DDS shared-memory files (segments and ports) that process ``pid`` maps."""
    sizes = {}
    for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
        path = line.split()[-1]
        if path.startswith("/dev/shm/fastdds_") and not path.endswith("_el"):
            try:
                sizes[path] = os.stat(path).st_size
            except FileNotFoundError:
                pass
    return sizes


@pytest.mark.ros
@pytest.mark.parametrize("profile", ["shipped", "none"])
def test_node_processes_really_use_the_profile(monkeypatch, profile):
    # the observable: the size of the node's own shared-memory segment (segment_size) and of its
    # listening ports (port_queue_capacity), as mapped into the node process; alone in its domain
    # (nobody sends to it) a node maps no other participant's segment
    from ride_sim.ros.processes import ProcessGroup

    if profile == "none":
        monkeypatch.setenv(FASTDDS_PROFILE_ENV, "")
    with ProcessGroup() as group:
        proc = group.start("listener", [sys.executable, "-c", _PARTICIPANT, "listener"])
        end = time.monotonic() + 60
        sizes = {}
        while time.monotonic() < end and proc.running:
            sizes = _mapped_fastdds_sizes(proc.pid)
            if sum(1 for p in sizes if "_port" in p) >= 2:  # its unicast ports are open
                break
            time.sleep(0.1)
        assert sizes, proc.stderr_tail()
    values = _profile_values(fastdds_profile({}))
    # its segments are new (a random name per participant; with the profile Fast DDS also keeps a
    # default-sized one); a port file can be a stale one of an earlier participant in this domain
    # (a killed node's), opened again
    segments = [size for path, size in sizes.items() if "_port" not in path]
    ports = [size for path, size in sizes.items() if "_port" in path]
    if profile == "shipped":
        assert max(segments) >= values["segment_size"], sizes
        assert max(ports) >= values["port_queue_capacity"] * 8, sizes  # its own unicast ports
    else:
        assert max(segments) < values["segment_size"] // 4, sizes


@pytest.mark.ros
@pytest.mark.parametrize("talker_has_profile", [True, False],
                         ids=["profile-to-plain", "plain-to-profile"])
def test_a_node_with_the_profile_talks_to_one_without(talker_has_profile):
    # a plain rclpy node (default QoS, Fast DDS defaults, as `ros2 topic echo`) and a node with
    # ride_sim's profile, in one domain, both ways
    import subprocess

    lease = reserve_domain()
    try:
        with_profile = isolated_ros_env(domain_id=lease.domain_id)
        plain = isolated_ros_env({**os.environ, FASTDDS_PROFILE_ENV: ""}, domain_id=lease.domain_id)
        assert "FASTDDS_DEFAULT_PROFILES_FILE" not in plain
        talker_env, listener_env = ((with_profile, plain) if talker_has_profile
                                    else (plain, with_profile))
        talker = subprocess.Popen([sys.executable, "-c", _PARTICIPANT, "talker"], env=talker_env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            listener = subprocess.run([sys.executable, "-c", _PARTICIPANT, "listener"],
                                      env=listener_env, capture_output=True, text=True, timeout=120)
        finally:
            talker.kill()
            talker.communicate(timeout=30)
        assert listener.stdout.strip() == "hello", listener.stderr[-2000:]
    finally:
        lease.release()
