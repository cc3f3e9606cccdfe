"""Start ROS 2 node processes that stay on this machine, in a DDS domain of their own.

Three things every run of ride_sim needs and that are easy to get wrong:

* **Isolation.** :func:`isolated_ros_env` gives an environment whose DDS traffic stays on
  localhost (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no static peers, no discovery server,
  no Fast DDS profile file that could add peers) in a ``ROS_DOMAIN_ID`` that no other concurrent
  ride_sim run uses. Domains are reserved with an advisory lock file per domain
  (``$RIDE_SIM_DOMAIN_LOCK_DIR`` or ``/tmp/ride_sim_ros_domains/<id>.lock``, ``flock``); the
  kernel drops the lock when its holder dies, so a crashed run never leaves a domain taken.
  Parallel pytest-xdist workers are separate processes and so get separate domains.
* **No process left behind.** :class:`NodeProcess` starts each node in a session (and process
  group) of its own, stops it with SIGINT, then SIGTERM, then SIGKILL after timeouts, and kills
  what is left of its process group. Live children are stopped by an ``atexit`` hook and by
  SIGTERM/SIGHUP handlers in the parent; a child that calls :func:`die_with_parent` is also
  sent SIGTERM by the kernel when the parent dies without cleaning up (SIGKILL).
* **Diagnosable failures.** stdout and stderr of every child go to files, and the tails are kept
  in :class:`ProcessResult` with the exit code.

This module does not import rclpy.
"""

from __future__ import annotations

import atexit
import ctypes
import errno
import fcntl
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from ..errors import ConfigError

#: Domain ids handed out by :func:`reserve_domain` (inclusive bounds).
DOMAIN_MIN = 1
DOMAIN_MAX = 101
#: Highest domain id ROS 2 accepts on Linux at all.
_DOMAIN_LIMIT = 232

LOCK_DIR_ENV = "RIDE_SIM_DOMAIN_LOCK_DIR"
PARENT_PID_ENV = "RIDE_SIM_PARENT_PID"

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
    count = DOMAIN_MAX - DOMAIN_MIN + 1
    if preferred is not None:
        start = _check_domain(preferred) - DOMAIN_MIN
    else:
        start = (os.getpid() * 2654435761) % count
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


def _check_domain(domain_id: Any) -> int:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= _DOMAIN_LIMIT:
        raise ConfigError(f"ROS domain id must be a whole number in 0..{_DOMAIN_LIMIT}, got {domain_id!r}",
                          source="argument", key="domain_id")
    return domain_id


def isolated_ros_env(base_env: Mapping[str, str] | None = None, domain_id: int | None = None) -> dict[str, str]:
    """An environment for ROS 2 processes whose traffic stays on this machine.

    ``base_env`` defaults to ``os.environ``. ``domain_id`` defaults to :func:`process_domain`
    (one reserved domain per parent process); pass :meth:`reserve_domain`'s id for a fresh one.
    Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_DOMAIN_ID and
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp, and removes variables that add peers or profiles.
    """
    env = dict(os.environ if base_env is None else base_env)
    for name in _STRIPPED_VARIABLES:
        env.pop(name, None)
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
    for name in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION"):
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


# --------------------------------------------------------------------------------------------
# Command lines
# --------------------------------------------------------------------------------------------

def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    raise ConfigError(f"cannot pass {value!r} as a ROS parameter (use bool, int, float, str or a list)",
                      source="argument")


def format_param(value: Any) -> str:
    """A ROS parameter value as ``--ros-args -p name:=VALUE`` expects it (YAML)."""
    if isinstance(value, (list, tuple)):
        if not value:
            raise ConfigError("an empty list has no ROS parameter type; leave the parameter out",
                              source="argument")
        return "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
    return _yaml_scalar(value)


def ros_args(params: Mapping[str, Any] | None = None, *, node_name: str | None = None,
             remaps: Mapping[str, str] | None = None, log_level: str | None = None) -> list[str]:
    """``--ros-args -r __node:=NAME -r from:=to -p name:=value ...`` as a list (no shell quoting)."""
    args = ["--ros-args"]
    if node_name:
        args += ["-r", f"__node:={node_name}"]
    for src, dst in (remaps or {}).items():
        args += ["-r", f"{src}:={dst}"]
    for name, value in (params or {}).items():
        args += ["-p", f"{name}:={format_param(value)}"]
    if log_level:
        args += ["--log-level", log_level]
    return args


def module_command(module: str, params: Mapping[str, Any] | None = None, *, node_name: str | None = None,
                   remaps: Mapping[str, str] | None = None, log_level: str | None = None,
                   python: str | None = None, args: Sequence[str] = ()) -> list[str]:
    """``python -m MODULE ARGS --ros-args ...`` with this interpreter."""
    return [python or sys.executable, "-m", module, *args,
            *ros_args(params, node_name=node_name, remaps=remaps, log_level=log_level)]


def _source_root() -> str:
    return str(Path(__file__).resolve().parents[2])


def child_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment a node process gets: isolated, unbuffered, able to import this source."""
    env = isolated_ros_env() if env is None else dict(env)
    check_isolated(env)
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env[PARENT_PID_ENV] = str(os.getpid())
    root = _source_root()
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root not in parts:
        env["PYTHONPATH"] = os.pathsep.join([root, *parts])
    return env


# --------------------------------------------------------------------------------------------
# In the child
# --------------------------------------------------------------------------------------------

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only).

    Call it first thing in a node's ``main``. Covers the case no handler in the parent can: the
    parent killed with SIGKILL. Exits at once if the parent that started us (``RIDE_SIM_PARENT_PID``)
    is already gone. Returns False where prctl is not available. Note the kernel's rule: the
    signal comes when the *thread* that started the child exits, so start nodes from a thread
    that lives as long as the run (normally the main thread).
    """
    expected = os.environ.pop(PARENT_PID_ENV, None)  # not for our own children: their parent is us
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if expected and expected.isdigit() and os.getppid() != int(expected):
        os.kill(os.getpid(), sig)
    return True


# --------------------------------------------------------------------------------------------
# Processes
# --------------------------------------------------------------------------------------------

class ProcessResult(NamedTuple):
    """How one node process ended."""

    name: str
    pid: int
    returncode: int
    #: the strongest signal :meth:`NodeProcess.stop` had to send ("SIGINT", "SIGTERM",
    #: "SIGKILL"), or None when the process ended on its own
    stopped_with: str | None
    stdout_tail: str
    stderr_tail: str

    @property
    def ok(self) -> bool:
        """Exited 0, or ended by the SIGINT/SIGTERM it was asked to stop with."""
        return self.returncode == 0 or (self.stopped_with in ("SIGINT", "SIGTERM")
                                        and self.returncode in (-signal.SIGINT, -signal.SIGTERM, 130, 143))

    def describe(self) -> str:
        how = f", stopped with {self.stopped_with}" if self.stopped_with else ""
        code = (f"killed by {signal.Signals(-self.returncode).name}" if self.returncode < 0
                else f"exit code {self.returncode}")
        return f"{self.name} (pid {self.pid}): {code}{how}"


class ProcessFailed(RuntimeError):
    """A node process failed; carries its :class:`ProcessResult` (and the message names it)."""

    def __init__(self, result: ProcessResult, what: str = "failed"):
        self.result = result
        tail = result.stderr_tail.strip().splitlines()[-15:]
        text = f"{result.describe()} {what}"
        if tail:
            text += "\n  stderr tail:\n    " + "\n    ".join(tail)
        super().__init__(text)


def _tail(path: Path | None, max_bytes: int = 16_000, max_lines: int = 60) -> str:
    if path is None:
        return ""
    try:
        with open(path, "rb") as handle:
            handle.seek(0, os.SEEK_END)
            size = handle.tell()
            handle.seek(max(0, size - max_bytes))
            data = handle.read()
    except OSError:
        return ""
    lines = data.decode("utf-8", "replace").splitlines()
    return "\n".join(lines[-max_lines:])


_live: set[NodeProcess] = set()
_live_lock = threading.RLock()
_hooks_installed = False
_previous_handlers: dict[int, Any] = {}


def _install_parent_hooks() -> None:
    """atexit + SIGTERM/SIGHUP handlers that stop every live child (installed once)."""
    global _hooks_installed
    with _live_lock:
        if _hooks_installed:
            return
        _hooks_installed = True
        atexit.register(stop_all_children)
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGTERM, signal.SIGHUP):
            previous = signal.getsignal(sig)
            if previous is signal.SIG_IGN:
                continue
            _previous_handlers[sig] = previous
            signal.signal(sig, _on_parent_signal)


def _on_parent_signal(signum, frame) -> None:
    stop_all_children(sigint_timeout_s=2.0, sigterm_timeout_s=1.0)
    previous = _previous_handlers.get(signum, signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)
        return
    # Default action: die of the same signal, as if we had not been here.
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def stop_all_children(*, sigint_timeout_s: float = 3.0, sigterm_timeout_s: float = 1.0) -> None:
    """Stop every node process this process started and that is still running."""
    with _live_lock:
        procs = list(_live)
    if procs:
        stop_processes(procs, sigint_timeout_s=sigint_timeout_s, sigterm_timeout_s=sigterm_timeout_s)


def _wait_exited(procs: Sequence[NodeProcess], deadline: float) -> list[NodeProcess]:
    """Wait (without reaping) until all have exited or the deadline passes; returns the living."""
    pending = [p for p in procs if not p._exited_unreaped()]
    while pending and time.monotonic() < deadline:
        time.sleep(0.01)
        pending = [p for p in pending if not p._exited_unreaped()]
    return pending


def stop_processes(procs: Sequence[NodeProcess], *, sigint_timeout_s: float = 5.0,
                   sigterm_timeout_s: float = 2.0) -> list[ProcessResult]:
    """Stop several processes at once: SIGINT all, wait, SIGTERM the rest, wait, SIGKILL.

    Each process's whole process group is sent the signal, and once the leader has exited
    (before it is reaped, so its group id cannot have been reused) any member still in the
    group is killed.
    """
    started = [p for p in procs if p._popen is not None]
    pending = [p for p in started if not p._exited_unreaped()]
    for sig, timeout_s in ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, sigterm_timeout_s),
                           (signal.SIGKILL, 5.0)):
        if not pending:
            break
        for proc in pending:
            proc._stopped_with = signal.Signals(sig).name
            proc._signal_group(sig)
        pending = _wait_exited(pending, time.monotonic() + timeout_s)
    return [proc._reap() for proc in started]


class NodeProcess:
    """One node process: started in a new session, stopped SIGINT -> SIGTERM -> SIGKILL.

    ``argv`` is the command (see :func:`module_command`). ``env`` defaults to
    :func:`isolated_ros_env` and must be isolated (:func:`check_isolated`). stdout and stderr go
    to files in ``log_dir`` (a temporary folder by default, removed when the process is reaped).
    """

    def __init__(self, name: str, argv: Sequence[str], *, env: Mapping[str, str] | None = None,
                 cwd: str | os.PathLike | None = None, log_dir: str | os.PathLike | None = None):
        if not argv:
            raise ConfigError("empty command", source="argument", key=name)
        self.name = name
        self.argv = [os.fspath(a) for a in argv]
        self.env = child_env(env)
        self.cwd = cwd
        self._keep_logs = log_dir is not None
        self._log_dir = Path(log_dir) if log_dir is not None else None
        self._popen = None
        self._stdout_path: Path | None = None
        self._stderr_path: Path | None = None
        self._stopped_with: str | None = None
        self._result: ProcessResult | None = None

    def start(self) -> NodeProcess:
        import subprocess

        if self._popen is not None:
            raise RuntimeError(f"{self.name} already started")
        _install_parent_hooks()
        if self._log_dir is None:
            self._log_dir = Path(tempfile.mkdtemp(prefix=f"ride_sim_{self.name}_"))
        else:
            self._log_dir.mkdir(parents=True, exist_ok=True)
        self._stdout_path = self._log_dir / f"{self.name}.stdout.log"
        self._stderr_path = self._log_dir / f"{self.name}.stderr.log"
        with open(self._stdout_path, "wb") as out, open(self._stderr_path, "wb") as err:
            with _live_lock:
                self._popen = subprocess.Popen(
                    self.argv, env=self.env, cwd=self.cwd, stdin=subprocess.DEVNULL, stdout=out,
                    stderr=err, start_new_session=True, close_fds=True)
                _live.add(self)
        return self

    # -- state ---------------------------------------------------------------------------------
    @property
    def pid(self) -> int:
        if self._popen is None:
            raise RuntimeError(f"{self.name} not started")
        return self._popen.pid

    @property
    def started(self) -> bool:
        return self._popen is not None

    @property
    def running(self) -> bool:
        return self._popen is not None and self._result is None and not self._exited_unreaped()

    @property
    def returncode(self) -> int | None:
        """The exit code once the process has ended (negative: killed by that signal)."""
        if self._result is not None:
            return self._result.returncode
        if self._popen is not None and self._exited_unreaped():
            return self._reap().returncode
        return None

    @property
    def result(self) -> ProcessResult | None:
        return self._result

    def stdout_tail(self, max_lines: int = 60) -> str:
        if self._result is not None:
            return "\n".join(self._result.stdout_tail.splitlines()[-max_lines:])
        return _tail(self._stdout_path, max_lines=max_lines)

    def stderr_tail(self, max_lines: int = 60) -> str:
        if self._result is not None:
            return "\n".join(self._result.stderr_tail.splitlines()[-max_lines:])
        return _tail(self._stderr_path, max_lines=max_lines)

    # -- control -------------------------------------------------------------------------------
    def wait(self, timeout_s: float | None = None) -> ProcessResult:
        """Wait for the process to end by itself; TimeoutError (process left running) on timeout."""
        if self._popen is None:
            raise RuntimeError(f"{self.name} not started")
        deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
        while not self._exited_unreaped():
            if time.monotonic() >= deadline:
                raise TimeoutError(f"{self.name} (pid {self.pid}) still running after {timeout_s:g} s")
            time.sleep(0.01)
        return self._reap()

    def stop(self, *, sigint_timeout_s: float = 5.0, sigterm_timeout_s: float = 2.0) -> ProcessResult:
        """SIGINT, then SIGTERM after ``sigint_timeout_s``, then SIGKILL; returns the result."""
        if self._popen is None:
            raise RuntimeError(f"{self.name} not started")
        return stop_processes([self], sigint_timeout_s=sigint_timeout_s, sigterm_timeout_s=sigterm_timeout_s)[0]

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process (not its group)."""
        if self._popen is not None and self._result is None:
            try:
                os.kill(self._popen.pid, sig)
            except ProcessLookupError:
                pass

    def check(self) -> None:
        """Raise ProcessFailed if the process has ended with a failure."""
        code = self.returncode
        if code is not None and not self._result.ok:
            raise ProcessFailed(self._result)

    # -- internals -----------------------------------------------------------------------------
    def _exited_unreaped(self) -> bool:
        """True once the child has exited; leaves it a zombie so its pid/pgid stay reserved."""
        if self._result is not None:
            return True
        try:
            info = os.waitid(os.P_PID, self._popen.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
        except ChildProcessError:
            return True  # already reaped elsewhere
        return info is not None

    def _signal_group(self, sig: int) -> None:
        if self._result is not None:
            return
        try:
            os.killpg(self._popen.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def _reap(self) -> ProcessResult:
        if self._result is not None:
            return self._result
        # The leader has exited but is not reaped: its group id is still ours. Kill stragglers.
        try:
            os.killpg(self._popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        returncode = self._popen.wait()
        self._result = ProcessResult(
            self.name, self._popen.pid, returncode, self._stopped_with,
            _tail(self._stdout_path), _tail(self._stderr_path))
        with _live_lock:
            _live.discard(self)
        if not self._keep_logs and self._log_dir is not None:
            shutil.rmtree(self._log_dir, ignore_errors=True)
        return self._result

    def __repr__(self) -> str:
        state = "not started" if self._popen is None else (
            f"pid {self._popen.pid}, " + ("running" if self.running else f"exit {self.returncode}"))
        return f"NodeProcess({self.name!r}, {state})"


class ProcessGroup:
    """Several node processes of one run, sharing one isolated environment.

    >>> with ProcessGroup() as group:                         # doctest: +SKIP
    ...     rec = group.start_module("recorder", "ride_sim.ros.recorder", {"bag": "out/run1"})
    ...     group.start("pub", [sys.executable, "pub.py"])
    ...     group.wait(["pub"], timeout_s=30)
    ...     results = group.stop()                            # SIGINT -> SIGTERM -> SIGKILL
    """

    def __init__(self, *, env: Mapping[str, str] | None = None, domain_id: int | None = None,
                 log_dir: str | os.PathLike | None = None, sigint_timeout_s: float = 5.0,
                 sigterm_timeout_s: float = 2.0):
        self._lease: DomainLease | None = None
        if env is None:
            if domain_id is None:
                self._lease = reserve_domain()
                domain_id = self._lease.domain_id
            env = isolated_ros_env(domain_id=domain_id)
        check_isolated(env)
        self.env = dict(env)
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self.processes: dict[str, NodeProcess] = {}

    @property
    def domain_id(self) -> int:
        return int(self.env["ROS_DOMAIN_ID"])

    def start(self, name: str, argv: Sequence[str], *, env_overrides: Mapping[str, str] | None = None,
              cwd: str | os.PathLike | None = None) -> NodeProcess:
        if name in self.processes:
            raise ConfigError(f"a process named '{name}' is already in this group", source="argument")
        env = {**self.env, **(env_overrides or {})}
        proc = NodeProcess(name, argv, env=env, cwd=cwd, log_dir=self.log_dir)
        self.processes[name] = proc
        return proc.start()

    def start_module(self, name: str, module: str, params: Mapping[str, Any] | None = None, *,
                     node_name: str | None = None, remaps: Mapping[str, str] | None = None,
                     args: Sequence[str] = (), env_overrides: Mapping[str, str] | None = None) -> NodeProcess:
        """Start ``python -m module --ros-args -p ...`` (see :func:`module_command`)."""
        argv = module_command(module, params, node_name=node_name, remaps=remaps, args=args)
        return self.start(name, argv, env_overrides=env_overrides)

    def __getitem__(self, name: str) -> NodeProcess:
        return self.processes[name]

    def _select(self, names: Sequence[str] | None) -> list[NodeProcess]:
        if names is None:
            return list(self.processes.values())
        unknown = [n for n in names if n not in self.processes]
        if unknown:
            raise KeyError(f"no process named {unknown[0]!r} in this group")
        return [self.processes[n] for n in names]

    def wait(self, names: Sequence[str] | None = None, timeout_s: float | None = None) -> dict[str, ProcessResult]:
        """Wait until the named processes (default all) end by themselves.

        TimeoutError names those still running (they are left running; :meth:`stop` them).
        """
        procs = self._select(names)
        deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
        living = _wait_exited(procs, deadline)
        if living:
            raise TimeoutError("still running after %g s: %s" % (timeout_s, ", ".join(p.name for p in living)))
        return {p.name: p._reap() for p in procs}

    def failed(self) -> list[ProcessResult]:
        """Results of processes that have already ended with a failure (running ones are skipped)."""
        out = []
        for proc in self.processes.values():
            if proc.started and proc.returncode is not None and not proc.result.ok:
                out.append(proc.result)
        return out

    def check(self) -> None:
        """Raise ProcessFailed for the first process that has ended with a failure."""
        failed = self.failed()
        if failed:
            raise ProcessFailed(failed[0])

    def stop(self, names: Sequence[str] | None = None) -> dict[str, ProcessResult]:
        """Stop the named processes (default all) together; returns every selected result."""
        procs = [p for p in self._select(names) if p.started]
        results = stop_processes(procs, sigint_timeout_s=self.sigint_timeout_s,
                                 sigterm_timeout_s=self.sigterm_timeout_s)
        return {r.name: r for r in results}

    @property
    def results(self) -> dict[str, ProcessResult]:
        return {n: p.result for n, p in self.processes.items() if p.result is not None}

    def close(self) -> dict[str, ProcessResult]:
        """Stop everything still running and release the group's domain."""
        try:
            self.stop()
        finally:
            if self._lease is not None:
                self._lease.release()
        return self.results

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
