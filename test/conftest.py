import os
import signal
import sys
import time
from pathlib import Path

import pytest

# The packages are bound before test/ joins sys.path: test/ride_sim, test/ride_road and
# test/ride_controller are folders of tests, and once test/ is on the path they would be found as
# namespace packages of those names wherever the real ones are not on sys.path themselves (an
# editable install, run through the `pytest` script rather than `python -m pytest`).
import ride_controller  # noqa: E402,F401
import ride_road  # noqa: E402,F401
import ride_sim  # noqa: E402,F401

# the helpers shared by tests (bag_messages.py, readonly_fs.py, ...) import as plain modules
sys.path.insert(0, str(Path(__file__).parent))
# (and the checks among them report a failing assert as a test's own would)
pytest.register_assert_rewrite("bag_checks", "cli_checks", "process_checks", "ctms_bus")

from tiers import TIER_MODULES, TIERS, missing  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# A shell without job control starts a background job (`make test &`, a CI step run that way)
# with SIGINT ignored, and every process the tests start inherits that: a `ride-sim run`, a node,
# a test's own child would then ignore the SIGINT the tests send to check how they stop (three
# such tests failed on a clone whose `make test` was started in the background). The tests are
# about this code's answer to SIGINT, not the shell's, so they run with Python's default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


#: session fixtures every test uses (no reason to keep their tests on one worker)
_SESSION_AUTOUSE = {"node_logs_in_the_session_temp"}


def _tier_of(path: Path) -> str | None:
    """The tier folder (test/ros, test/cluster, test/system) that holds ``path``, or None."""
    try:
        parts = path.resolve().relative_to(Path(__file__).resolve().parent).parts
    except ValueError:
        return None
    return parts[0] if len(parts) > 1 and parts[0] in TIERS else None


def _own_conftest(baseid: str) -> bool:
    """A fixture of one of the suite's conftest.py files (not of a plugin, not of a test file)."""
    return baseid == "test" or (baseid.startswith("test/") and not baseid.endswith(".py"))


@pytest.hookimpl(tryfirst=True)  # the markers are on before -m deselects by them
def pytest_collection_modifyitems(config, items):
    """Each test of a tier folder gets the tier's marker (``-m "not ros"`` and the like); a test
    marked ``ros`` or ``cluster`` anywhere skips, saying why, where that tier's packages are not
    installed (the tier folders themselves skip as a whole: their conftest.py).

    Under pytest-xdist (``make test`` runs two workers), tests that share an expensive fixture
    run on one worker, so the fixture is built once: a session fixture of a conftest of the suite
    (the colcon build) groups its tests by the fixture's name, a module fixture (a co-simulation
    run that several tests read) by the module. ``--dist loadgroup`` honours the groups; every
    other test goes to whichever worker is free."""
    for item in items:
        tier = _tier_of(Path(str(item.path)))
        if tier is not None:
            item.add_marker(getattr(pytest.mark, tier))
        for marker in TIER_MODULES:
            if item.get_closest_marker(marker) is not None and (why := missing(marker)):
                item.add_marker(pytest.mark.skip(reason=why))
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        group = None
        for name in info.names_closure:
            for fixture in info.name2fixturedefs.get(name, ()):
                if fixture.scope == "session" and _own_conftest(fixture.baseid) and name not in _SESSION_AUTOUSE:
                    group = f"session:{name}"
                elif fixture.scope == "module" and group is None:
                    group = f"module:{item.module.__name__}"
        if _runs_sched_fifo_or_needs_the_cpu(item):
            group = "sched_fifo"
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))


#: tests whose fault injection needs the plant to get CPU while a peer is stopped
_NEED_THE_CPU = ("test_hung_controller_trips_the_watchdog_and_control_resumes",)


def _runs_sched_fifo_or_needs_the_cpu(item) -> bool:
    """Realtime co-simulations run their nodes SCHED_FIFO, which starves every normal process on
    two cores; they share one worker, so they never run beside each other or beside a test that
    needs the CPU at a given moment."""
    import inspect

    if item.name.split("[")[0] in _NEED_THE_CPU or "realtime" in item.name:
        return True
    function = getattr(item, "function", None)
    try:
        return function is not None and "ros" in item.keywords and "realtime" in inspect.getsource(function)
    except (OSError, TypeError):
        return False


def _cpu_lock_paths(config) -> tuple[Path, Path] | None:
    """The lock files the xdist workers of this run share (None without xdist)."""
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None:
        return None
    import tempfile

    base = Path(tempfile.gettempdir()) / f"ride_sim_tests_{workerinput['testrunuid']}"
    return base.with_suffix(".turnstile"), base.with_suffix(".lock")


# -- Fast DDS shared memory left by killed nodes ------------------------------------------------
SHM = Path("/dev/shm")


def _shm_in_use() -> set[str]:
    """Names of the files in /dev/shm that a live process has mapped or open."""
    names: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for line in (proc / "maps").read_text().splitlines():
                if "/dev/shm/" in line:
                    names.add(line.split("/dev/shm/", 1)[1].split(" (deleted)")[0].strip())
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    names.add(target[len("/dev/shm/"):])
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return names


def remove_stale_fastdds_shm() -> int:
    """Remove Fast DDS's shared-memory files (segments, ports, their lock files and mutexes) that
    no live process has mapped or open; how many.

    The tests kill node processes with SIGKILL on purpose, and a killed participant leaves its
    files behind. A machine that runs the suite often collects hundreds (408 here on
    2026-12-23), stale port mutexes among them. Suspected, not shown, in one run where a plant
    node could send but received nothing for 120 s. Fast DDS's `fastdds shm clean` does the same
    clean-up; the ROS wheels here do not ship that tool.
    """
    if not SHM.is_dir():
        return 0
    candidates = [p for p in SHM.iterdir() if p.name.startswith(("fastdds_", "sem.fastdds_"))]
    if not candidates:
        return 0
    in_use = _shm_in_use()
    removed = 0
    now = time.time()
    for path in candidates:
        if path.name in in_use:
            continue
        try:
            if path.stat().st_mtime > now - 60:  # (a participant starting now has not mapped it yet)
                continue
            path.unlink()
            removed += 1
        except OSError:
            pass
    return removed


def pytest_sessionstart(session):
    if not hasattr(session.config, "workerinput"):  # once, in the controller (or a plain run)
        remove_stale_fastdds_shm()


def pytest_runtest_teardown(item, nextitem):
    """After the last test of a module (where nodes may have been killed), clear what they left."""
    if nextitem is None or nextitem.module is not item.module:
        remove_stale_fastdds_shm()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test in the "sched_fifo" group runs alone: its nodes run SCHED_FIFO and take both cores
    (a realtime loop that cannot keep up never sleeps), so a test on the other worker would get no
    CPU meanwhile and its nodes' start-up or discovery would time out (seen on a busy host: a
    seed-report run's road node did not appear within 60 s). Every other test holds a shared lock
    for its setup (module fixtures included), call and teardown; a sched_fifo test holds it
    exclusively. The turnstile keeps a waiting sched_fifo test from being overtaken."""
    import fcntl

    paths = _cpu_lock_paths(item.config)
    if paths is None:
        yield
        return
    exclusive = _runs_sched_fifo_or_needs_the_cpu(item)
    turnstile = open(paths[0], "a+")
    lock = open(paths[1], "a+")
    try:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(turnstile, fcntl.LOCK_UN)
        yield
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()
        turnstile.close()


@pytest.fixture(scope="session", autouse=True)
def node_logs_in_the_session_temp(tmp_path_factory):
    """``cosim.run`` and ``ProcessGroup`` keep their node logs in a new folder of the system's temp
    folder when they are given none (``/tmp/ride_sim_run_*``: a user reads them after a failed
    run), and a test run makes about a hundred of them. In the tests those folders go under
    pytest's own base temp folder instead, which pytest prunes (it keeps the last three runs).
    Only this process's calls change: the nodes the tests start, and the ROS domain locks (not
    made by mkdtemp), keep the system's temp folder."""
    import tempfile

    base = tmp_path_factory.mktemp("node_logs")
    real = tempfile.mkdtemp

    def mkdtemp(suffix=None, prefix=None, dir=None):
        if dir is None and prefix and prefix.startswith("ride_sim_"):
            dir = base
        return real(suffix, prefix, dir)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tempfile, "mkdtemp", mkdtemp)
        yield base
