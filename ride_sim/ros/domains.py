"""DDS domains that stay on this machine, one per concurrent ride_sim run.

:func:`isolated_ros_env` gives an environment whose DDS traffic stays on localhost
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no static peers, no discovery server, no Fast DDS
profile file of the user's that could add peers: only ride_sim's own, :func:`fastdds_profile`) in a
``ROS_DOMAIN_ID`` that no other concurrent ride_sim run uses. Domains are reserved with an
advisory lock file per domain (``$RIDE_SIM_DOMAIN_LOCK_DIR`` or
``/tmp/ride_sim_ros_domains/<id>.lock``, ``flock``); the kernel drops the lock when its holder
dies, so a crashed run never leaves a domain taken. Parallel pytest-xdist workers are separate
processes and so get separate domains. The node processes themselves: :mod:`ride_sim.ros.processes`.

This module does not import rclpy.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import tempfile
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ride_sim.core.errors import ConfigError

#: Domain ids handed out by :func:`reserve_domain` (inclusive bounds).
DOMAIN_MIN = 1
DOMAIN_MAX = 101
#: Highest domain id ROS 2 accepts on Linux at all.
_DOMAIN_LIMIT = 232

LOCK_DIR_ENV = "RIDE_SIM_DOMAIN_LOCK_DIR"
_reservations = 0  # reserve_domain calls without a preferred domain in this process so far
PARENT_PID_ENV = "RIDE_SIM_PARENT_PID"
#: Names the Fast DDS profile file the node processes get instead of ride_sim's; empty: none.
FASTDDS_PROFILE_ENV = "RIDE_SIM_FASTDDS_PROFILE"
#: ride_sim's Fast DDS profile, relative to the config folder (config/ or share/ride_sim/config/).
FASTDDS_PROFILE_NAME = Path("dds") / "fastdds_ride_sim.xml"
#: The recorder's profile: the same with a 15 s dead-reader check of its own port.
FASTDDS_RECORDER_PROFILE_NAME = Path("dds") / "fastdds_ride_sim_recorder.xml"

#: Variables that could send DDS traffic elsewhere or change the middleware; removed.
_STRIPPED_VARIABLES = (
    "ROS_LOCALHOST_ONLY",  # deprecated; ROS_AUTOMATIC_DISCOVERY_RANGE replaces it
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",
    "ROS_SUPER_CLIENT",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "FASTDDS_ENVIRONMENT_FILE",
    "RMW_IMPLEMENTATION",
)


# --------------------------------------------------------------------------------------------
# Domains
# --------------------------------------------------------------------------------------------

def _lock_dir() -> Path:
    return Path(os.environ.get(LOCK_DIR_ENV) or Path(tempfile.gettempdir()) / "ride_sim_ros_domains")


def _udp_port_free(port: int) -> bool:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("0.0.0.0", port))
        return True
    except OSError:
        return False
    finally:
        sock.close()


def _domain_looks_busy(domain_id: int) -> bool:
    """True when a DDS participant (of anybody, not just ride_sim) already uses this domain here.

    The first Fast DDS participant of a domain binds unicast metatraffic port
    7400 + 250 * domain + 10 (RTPS well-known ports); a taken port means the domain is in use.
    """
    return not _udp_port_free(7400 + 250 * domain_id + 10)


class DomainLease:
    """A ``ROS_DOMAIN_ID`` reserved for this process until :meth:`release` (or process exit)."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    @property
    def held(self) -> bool:
        return self._handle is not None

    def release(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            try:
                fcntl.flock(handle, fcntl.LOCK_UN)
            finally:
                handle.close()

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def __repr__(self) -> str:
        return f"DomainLease(domain_id={self.domain_id}, held={self.held})"


def reserve_domain(preferred: int | None = None, *, lock_dir: str | os.PathLike | None = None) -> DomainLease:
    """Reserve a domain id in DOMAIN_MIN..DOMAIN_MAX that no other ride_sim process holds.

    The search starts at ``preferred`` or at a slot derived from the PID (so concurrent runs
    rarely even contend) and skips domains that another DDS participant on this machine already
    uses. The lock is ``flock`` on a file per domain and is not inherited by child processes.
    """
    folder = Path(lock_dir) if lock_dir is not None else _lock_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.chmod(folder, 0o1777)
    except PermissionError:
        pass
    except OSError as exc:
        raise ConfigError(f"cannot create domain lock folder ({exc.strerror})", source=str(folder)) from None
    global _reservations
    count = DOMAIN_MAX - DOMAIN_MIN + 1
    if preferred is not None:
        start = _check_domain(preferred) - DOMAIN_MIN
    else:
        # a slot from the PID, moved on by every reservation of this process: a long-lived process
        # (a test worker) does not put run after run in one domain, where a participant killed
        # in the last run can leave shared-memory ports that the next run's participants, with the
        # same participant ids, open again (the "deaf plant": bench/DESIGN_NOTES.md, "Fast DDS
        # deadlock at node start-up and teardown")
        start = (os.getpid() * 2654435761 + 37 * _reservations) % count
        _reservations += 1
    for step in range(count):
        domain_id = DOMAIN_MIN + (start + step) % count
        path = folder / f"{domain_id}.lock"
        try:
            handle = open(path, "a+")  # noqa: SIM115 - held for the lease's lifetime
        except OSError:
            continue
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            handle.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                continue
            raise
        if _domain_looks_busy(domain_id):
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
            continue
        try:
            os.set_inheritable(handle.fileno(), False)
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}\n")
            handle.flush()
        except OSError:
            pass
        return DomainLease(domain_id, handle)
    raise ConfigError(f"no free ROS domain id in {DOMAIN_MIN}..{DOMAIN_MAX} (all locked under {folder})")


_process_lease: DomainLease | None = None
_process_lease_pid: int | None = None
_lease_lock = threading.Lock()


def process_domain() -> int:
    """The domain id reserved for this process, reserved on first use and held until exit."""
    global _process_lease, _process_lease_pid
    with _lease_lock:
        if _process_lease is None or _process_lease_pid != os.getpid():  # fork: reserve anew
            _process_lease = reserve_domain()
            _process_lease_pid = os.getpid()
        return _process_lease.domain_id


@dataclass(frozen=True)
class DomainChoice:
    """The ROS domain a command works in, and where the choice came from."""

    domain_id: int | None  # None: reserve a free isolated one (reserve_domain)
    source: str  # "--domain-id", "ROS_DOMAIN_ID", "free" or "default"

    def describe(self) -> str:
        if self.source == "--domain-id":
            return f"ROS domain {self.domain_id} (--domain-id)"
        if self.source == "ROS_DOMAIN_ID":
            return f"ROS domain {self.domain_id} (from ROS_DOMAIN_ID; --domain-id to choose another)"
        if self.source == "free":
            return "a free ROS domain of its own (neither --domain-id nor ROS_DOMAIN_ID given)"
        return f"ROS domain {self.domain_id} (the default: neither --domain-id nor ROS_DOMAIN_ID given)"


def choose_domain(given: int | None, *, default: int | None,
                  environ: Mapping[str, str] | None = None) -> DomainChoice:
    """The one rule of ``ride-sim run``, ``play`` and ``sweep report --verify``: ``given``
    (``--domain-id``) when not None, else ``ROS_DOMAIN_ID`` when set (not empty), else ``default``
    (None: a free isolated domain, reserved by the run; ``play``: 0). A value out of 0..232, or an
    ``ROS_DOMAIN_ID`` that is not a whole number, is a ConfigError naming where it came from."""
    if given is not None:
        return DomainChoice(_check_domain(given, key="--domain-id"), "--domain-id")
    text = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if text:
        if not text.isdigit() or int(text) > _DOMAIN_LIMIT:
            raise ConfigError(f"must be a whole number in 0..{_DOMAIN_LIMIT}, got '{text}' (unset it, or give "
                              "--domain-id)", source="environment", key="ROS_DOMAIN_ID")
        return DomainChoice(int(text), "ROS_DOMAIN_ID")
    return DomainChoice(default, "free" if default is None else "default")


def _check_domain(domain_id: Any, key: str = "domain_id") -> int:
    """``domain_id`` if it is a ROS domain id (a whole number in 0..232), else ConfigError on ``key``."""
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= _DOMAIN_LIMIT:
        raise ConfigError(f"must be a whole number in 0..{_DOMAIN_LIMIT}, got {domain_id!r}",
                          source="argument", key=key)
    return domain_id


def fastdds_profile(environ: Mapping[str, str] | None = None, *, recorder: bool = False) -> Path | None:
    """The Fast DDS XML profile file a ride_sim node process loads, or None for none.

    ride_sim's own profiles (``config/dds/``, installed to ``share/ride_sim/config/dds/``) keep
    Fast DDS's default transports and deepen their shared-memory queues; the recorder's
    (``fastdds_ride_sim_recorder.xml``) also slows the check for a dead reader of its own port to
    15 s, so that a recorder not scheduled for seconds loses no best-effort sample in the
    transport; the other nodes' (``fastdds_ride_sim.xml``) keep Fast DDS's 1 s, so that a node
    killed and started again is sent its messages at once (bench/DESIGN_NOTES.md, "Transport
    queues and a reader that is not scheduled"). ``$RIDE_SIM_FASTDDS_PROFILE`` replaces both with
    another file (an empty value: no profile, Fast DDS's defaults).

    Args:
        environ: The environment to read ``RIDE_SIM_FASTDDS_PROFILE`` from (default
            ``os.environ``).
        recorder: The recorder's profile instead of the other nodes'.

    Returns:
        The profile's path, or None when ``RIDE_SIM_FASTDDS_PROFILE`` is set and empty.

    Raises:
        ConfigError: The named file, or the shipped profile, does not exist.
    """
    from ride_sim.core.config import config_root

    text = (os.environ if environ is None else environ).get(FASTDDS_PROFILE_ENV)
    if text is not None:
        if not text.strip():
            return None
        path = Path(text).expanduser()
        if not path.is_file():
            raise ConfigError(f"no such Fast DDS profile file: '{text}'", source="environment",
                              key=FASTDDS_PROFILE_ENV)
        return path.resolve()
    # the shipped file, also when $RIDE_SIM_CONFIG_DIR names a config folder without one
    name = FASTDDS_RECORDER_PROFILE_NAME if recorder else FASTDDS_PROFILE_NAME
    for root in (config_root(), Path(__file__).resolve().parents[2] / "config"):
        if (root / name).is_file():
            return (root / name).resolve()
    raise ConfigError(f"ride_sim's Fast DDS profile {name} is not installed under "
                      f"{config_root()} (reinstall ride_sim, or set {FASTDDS_PROFILE_ENV})",
                      source="environment")


def recorder_profile_env(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """What the recorder's environment changes in :func:`isolated_ros_env`'s: its own Fast DDS
    profile (:func:`fastdds_profile` with ``recorder=True``), unless ``$RIDE_SIM_FASTDDS_PROFILE``
    (read from ``environ``, default ``os.environ``) chose one profile, or none, for every node."""
    env = os.environ if environ is None else environ
    if env.get(FASTDDS_PROFILE_ENV) is not None:
        return {}
    return {"FASTDDS_DEFAULT_PROFILES_FILE": str(fastdds_profile(env, recorder=True))}


def isolated_ros_env(base_env: Mapping[str, str] | None = None, domain_id: int | None = None) -> dict[str, str]:
    """An environment for ROS 2 processes whose traffic stays on this machine.

    ``base_env`` defaults to ``os.environ``. ``domain_id`` defaults to :func:`process_domain`
    (one reserved domain per parent process); pass :meth:`reserve_domain`'s id for a fresh one.
    Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_DOMAIN_ID and
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp, and removes variables that add peers or profiles;
    then sets FASTDDS_DEFAULT_PROFILES_FILE to :func:`fastdds_profile` (read from ``base_env``),
    unless that is None.
    """
    env = dict(os.environ if base_env is None else base_env)
    profile = fastdds_profile(env)
    for name in _STRIPPED_VARIABLES:
        env.pop(name, None)
    if profile is not None:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(process_domain() if domain_id is None else _check_domain(domain_id))
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    return env


def isolate_this_process(domain_id: int | None = None) -> int:
    """Apply :func:`isolated_ros_env` to ``os.environ`` (before rclpy.init) for in-process nodes.

    The middleware reads these variables when the context and nodes are created, so call this
    before ``rclpy.init`` and pass the returned domain id to it (``rclpy.init(domain_id=...)``).
    """
    env = isolated_ros_env(domain_id=domain_id)
    for name in _STRIPPED_VARIABLES:
        os.environ.pop(name, None)
    for name in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION",
                 "FASTDDS_DEFAULT_PROFILES_FILE"):
        if name in env:
            os.environ[name] = env[name]
    return int(env["ROS_DOMAIN_ID"])


def check_isolated(env: Mapping[str, str]) -> None:
    """Refuse an environment that would let DDS discovery leave this machine."""
    problems = []
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        problems.append("ROS_AUTOMATIC_DISCOVERY_RANGE is not LOCALHOST")
    if not env.get("ROS_DOMAIN_ID", "").isdigit():
        problems.append("ROS_DOMAIN_ID is not set")
    for name in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
        if env.get(name):
            problems.append(f"{name} is set")
    if problems:
        raise ConfigError("environment is not isolated: " + "; ".join(problems)
                          + " (build it with isolated_ros_env())", source="environment")
