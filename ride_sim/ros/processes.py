"""Start ROS 2 node processes and leave none behind, with failures that can be diagnosed.

* **No process left behind.** :class:`NodeProcess` starts each node in a session (and process
  group) of its own, stops it with SIGINT, then SIGTERM, then SIGKILL after timeouts, and kills
  what is left of its process group. Live children are stopped by an ``atexit`` hook and by
  SIGTERM/SIGHUP handlers in the parent; a child that calls :func:`die_with_parent` is also
  sent SIGTERM by the kernel when the parent dies without cleaning up (SIGKILL).
* **Diagnosable failures.** stdout and stderr of every child go to files, and the tails are kept
  in :class:`ProcessResult` with the exit code.

Every child runs in an isolated domain (:mod:`ride_sim.ros.domains`). This module does not import rclpy.
"""

from __future__ import annotations

import atexit
import ctypes
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import PARENT_PID_ENV, DomainLease, check_isolated, isolated_ros_env, reserve_domain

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
    # time for a recorder to finalise its bag on a busy machine before the escalation
    stop_all_children(sigint_timeout_s=5.0, sigterm_timeout_s=3.0)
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

    @property
    def stdout_path(self) -> Path | None:
        """The file the process's stdout goes to (None before :meth:`start`)."""
        return self._stdout_path

    @property
    def stderr_path(self) -> Path | None:
        """The file the process's stderr goes to (None before :meth:`start`)."""
        return self._stderr_path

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

    def stop(self, names: Sequence[str] | None = None, *,
             sigint_timeout_s: float | None = None) -> dict[str, ProcessResult]:
        """Stop the named processes (default all) together; returns every selected result.

        ``sigint_timeout_s``: how long they get after SIGINT before SIGTERM (default the group's)."""
        procs = [p for p in self._select(names) if p.started]
        grace = self.sigint_timeout_s if sigint_timeout_s is None else sigint_timeout_s
        results = stop_processes(procs, sigint_timeout_s=grace, sigterm_timeout_s=self.sigterm_timeout_s)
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
