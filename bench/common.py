"""What every benchmark section shares: the machine, the load probe, timing, checks and figures.

Load. The machine is shared, so every figure carries the 1-minute load average when it was
taken and, more telling, the *foreign* CPU during its measurement: the cores busy machine-wide
(/proc/stat) minus the CPU this process and its waited-for children used (os.times). A figure
measured while others took more than ``MAX_FOREIGN_CORES`` is measured again (up to the
section's retries) and the attempt with the least foreign load is kept, whatever its speed.

Checks. A benchmark that times a wrong result is worthless: every section checks what it timed
(:func:`check`, :func:`check_close`) and raises :class:`CheckFailed` when it is wrong, which
makes ``bench/run.py`` exit non-zero.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ride_sim.core.comparison import max_relative_error

REPO = Path(__file__).resolve().parent.parent
CLK_TCK = os.sysconf("SC_CLK_TCK")
N_CPU = os.cpu_count() or 1
#: foreign CPU (cores) above which a measurement is repeated
MAX_FOREIGN_CORES = 0.35


class CheckFailed(AssertionError):
    """A benchmark computed a wrong result: the figure it timed is not valid."""


def check(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


# --------------------------------------------------------------------------------------------
# comparison rule of the test suite (ride_sim.core.comparison)
# --------------------------------------------------------------------------------------------

def relative_error(model, got: np.ndarray, expected: np.ndarray, columns=None) -> float:
    """Max |got - expected| / scale over the outputs ``columns`` of ``expected`` (all by default),
    on the test suite's scales: :func:`ride_sim.core.comparison.max_relative_error`."""
    return max_relative_error(model, got, expected, columns)


def check_close(model, name: str, got: np.ndarray, expected: np.ndarray, tol: float = 1e-9, columns=None) -> float:
    err = relative_error(model, got, expected, columns)
    check(np.isfinite(err) and err <= tol, f"{name}: relative error {err:.3g} > {tol:g}")
    return err


# --------------------------------------------------------------------------------------------
# machine
# --------------------------------------------------------------------------------------------

def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True,
                               text=True, timeout=10)
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> dict[str, str]:
    import scipy

    return {
        "CPU": cpu_model(),
        "cores": str(N_CPU),
        "memory": f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.1f} GiB",
        "kernel": platform.release(),
        "Python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "rclpy": _version("ros-rclpy"),
        "rmw_fastrtps_cpp": _version("ros-rmw-fastrtps-cpp"),
        "rosbags": _version("rosbags"),
        "python-control": _version("control"),
        "BLAS": _blas(),
        "RT throttling": _rt_throttling(),
        "commit": git_commit(),
    }


def _rt_throttling() -> str:
    """The kernel's budget for SCHED_FIFO threads (kernel.sched_rt_runtime_us of
    sched_rt_period_us): above it every realtime thread of a CPU is stopped for the rest of the
    period, 50 ms a second by default (section 4)."""
    try:
        runtime_us = int(Path("/proc/sys/kernel/sched_rt_runtime_us").read_text())
        period_us = int(Path("/proc/sys/kernel/sched_rt_period_us").read_text())
    except (OSError, ValueError):
        return "unknown"
    if runtime_us < 0:
        return "off (sched_rt_runtime_us -1)"
    return f"{runtime_us / 1e3:g} ms of every {period_us / 1e3:g} ms"


def _blas() -> str:
    try:
        cfg = np.show_config(mode="dicts")
        blas = cfg["Build Dependencies"]["blas"]
        return f"{blas.get('name')} {blas.get('version')}"
    except Exception:  # noqa: BLE001 - informational only
        return "unknown"


def load_average() -> tuple[float, float, float]:
    return os.getloadavg()


# --------------------------------------------------------------------------------------------
# load probe
# --------------------------------------------------------------------------------------------

def _busy_jiffies() -> tuple[int, int]:
    """(busy, total) jiffies of all CPUs since boot; busy includes steal (another VM's use)."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    values = [int(v) for v in fields[:8]]
    user, nice, system, idle, iowait, irq, softirq, steal = values + [0] * (8 - len(values))
    busy = user + nice + system + irq + softirq + steal
    return busy, busy + idle + iowait


def _own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


@dataclass
class Probe:
    """Wall time, own CPU and foreign CPU of one measurement (use as a context manager)."""

    wall_s: float = 0.0
    own_cores: float = 0.0
    busy_cores: float = 0.0
    load_start: tuple = ()
    load_end: tuple = ()

    def __enter__(self) -> "Probe":
        self.load_start = load_average()
        self._busy0 = _busy_jiffies()
        self._own0 = _own_cpu_s()
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.wall_s = time.perf_counter() - self._t0
        busy1 = _busy_jiffies()
        own1 = _own_cpu_s()
        self.load_end = load_average()
        dt = max(self.wall_s, 1e-9)
        d_busy, d_total = busy1[0] - self._busy0[0], busy1[1] - self._busy0[1]
        # /proc/stat counts in jiffies: too coarse below ~0.2 s, then only the load average helps
        self.busy_cores = N_CPU * d_busy / d_total if d_total > 0 else float("nan")
        self.own_cores = (own1 - self._own0) / dt

    @property
    def foreign_cores(self) -> float:
        if self.wall_s < 0.2 or not np.isfinite(self.busy_cores):
            return float("nan")
        return max(0.0, self.busy_cores - self.own_cores)

    def describe(self) -> str:
        f = self.foreign_cores
        foreign = "n/a" if not np.isfinite(f) else f"{f:.2f}"
        return f"load {self.load_end[0]:.2f}, foreign CPU {foreign} cores"


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------

@dataclass
class Figure:
    """One measured figure, next to its reference measured in the same run."""

    section: str
    name: str
    measured: str
    reference: str = ""
    target: str = ""
    met: bool | None = None  # None: no target
    load: str = ""
    note: str = ""
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        return "" if self.met is None else ("met" if self.met else "**not met**")


@dataclass
class Context:
    quick: bool
    work: Path
    retries: int = 2
    artifacts: dict[str, Any] = field(default_factory=dict)
    log: Callable[[str], None] = print
    deadline: float = float("inf")  # monotonic time after which no retry starts

    def measure(self, label: str, fn: Callable[[], Any], *, retries: int | None = None,
                max_foreign: float = MAX_FOREIGN_CORES) -> tuple[Any, Probe, int]:
        """Run ``fn`` under a probe; again (up to ``retries``) while the foreign load was high.

        Returns (result, probe, attempts) of the attempt with the least foreign load.
        """
        retries = self.retries if retries is None else retries
        best = None
        attempts = 0
        while True:
            attempts += 1
            with Probe() as probe:
                result = fn()
            foreign = probe.foreign_cores
            self.log(f"    {label}: {probe.wall_s:.2f} s ({probe.describe()})")
            # under 0.2 s /proc/stat is too coarse to tell (and the load average lags by a minute):
            # such a measurement is taken as it is
            score = foreign if np.isfinite(foreign) else 0.0
            if best is None or score < best[2]:
                best = (result, probe, score)
            high = score > max_foreign
            if not high or attempts > retries or time.monotonic() > self.deadline:
                break
            self.log(f"    {label}: the machine was busy, measuring again")
        return best[0], best[1], attempts


def load_note(probe: Probe, attempts: int = 1) -> str:
    text = probe.describe()
    if attempts > 1:
        text += f" (best of {attempts} attempts by load)"
    return text


def timeit(fn: Callable[[], Any], repeat: int, *, min_time_s: float = 0.0) -> tuple[float, float, Any]:
    """(min, median) wall seconds over ``repeat`` calls (more while under ``min_time_s``), and the last result."""
    times = []
    result = None
    start = time.perf_counter()
    while len(times) < repeat or time.perf_counter() - start < min_time_s:
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
        if len(times) > 100 * repeat:
            break
    return min(times), float(np.median(times)), result


def race(fns: dict[str, Callable[[], Any]], repeat: int) -> dict[str, tuple[float, float, Any]]:
    """Time several functions interleaved (a, b, c, a, b, c, ...), so a load change hits them alike."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    results: dict[str, Any] = {}
    for k, fn in fns.items():  # warm-up (imports, caches, first-touch allocations)
        results[k] = fn()
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            results[k] = fn()
            times[k].append(time.perf_counter() - t0)
    return {k: (min(v), float(np.median(v)), results[k]) for k, v in times.items()}


def fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def fmt_rate(per_s: float, unit: str = "steps/s") -> str:
    return f"{per_s:,.0f} {unit}"


def single_blas_env() -> dict[str, str]:
    """This environment with single-threaded BLAS, for a child process (must be set before numpy loads)."""
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def run_json(cmd: list[str], *, timeout_s: float, env: dict | None = None, cwd: Path | None = REPO) -> Any:
    """Run a command (from the repository, so ``-m bench.x`` works), parse the JSON that ends its
    stdout; raise with its stderr on failure."""
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env, cwd=cwd)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} ... exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    lines = [ln for ln in proc.stdout.strip().splitlines() if ln.strip()]
    return json.loads("\n".join(lines[lines.index(next(ln for ln in lines if ln.lstrip().startswith(("[", "{")))):]))


def python() -> str:
    return sys.executable
