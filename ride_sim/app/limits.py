"""Limits checked before work starts: steps, memory and disk are estimated, and refused in one line.

A run that cannot finish should be refused before it starts, not die hours later in MemoryError
or on a full disk. Two kinds of limit:

- the **budget** (soft): at most :data:`MAX_STEPS` steps per run, :data:`MAX_MEMORY_BYTES` of
  arrays for an offline run, :data:`MAX_BAG_BYTES` per bag, and a closed loop of at most
  :data:`MAX_LOOP_ORDER` states for the stability check (the actuator delay adds one state per
  actuator and step of delay; eigenvalues cost the cube of that). ``--allow-large`` lifts it;
- what the machine **has** (hard, never lifted): the memory available now (``MemAvailable``), the
  free space of the file system a bag or file goes to (``shutil.disk_usage``, less a reserve of
  :data:`DISK_RESERVE_BYTES`, or a tenth of a smaller file system: :func:`disk_reserve_bytes`), and
  an actuator delay no longer than the run. A refusal states the free space and the reserve.

Everything here is plain arithmetic on sizes (no model, no ROS), so that the command line can
check before it builds anything expensive. Each check raises :class:`~ride_sim.core.errors.ConfigError`
naming the option and value and giving the estimate.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError

MAX_STEPS = 10_000_000  # 2.8 h at 1 kHz
MAX_MEMORY_BYTES = 2_000_000_000
MAX_BAG_BYTES = 10 * 1000**3
MAX_LOOP_ORDER = 1000  # eigenvalues of a 1000-state loop: seconds; 10,000 states: an hour and 4.8 GB
DISK_RESERVE_BYTES = 64 * 1024**2  # left free on the file system after the estimate (at most: disk_reserve_bytes)
DISK_RESERVE_FRACTION = 0.1  # of a file system smaller than 10 x DISK_RESERVE_BYTES
RESERVE_RULE = "64 MiB, or a tenth of a smaller file system"
ALLOW_FLAG = "--allow-large"
LIFT = f"{ALLOW_FLAG} lifts the limit"

# bag storage overhead per message beyond its CDR bytes (record header, index entries), with a
# margin over what was measured (bench/DESIGN_NOTES.md, "Figures behind constants in the code")
STORAGE_OVERHEAD_BYTES = {"mcap": 64, "sqlite3": 96}
_PYTHON_ARRAY_BYTES = 112  # one small numpy array (a command in flight), empty


def human_bytes(n: float) -> str:
    """1.5 GB, 320 MB, 12 kB (decimal units)."""
    n = float(n)
    if not math.isfinite(n) or n >= 1e21:
        return f"{n:.3g} bytes"
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"


def _count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e9 else f"{n:.3g}"


def steps_of(duration_s: float, rate_hz: float) -> float:
    """Steps of a run, as a float (1e9 s at 1 kHz must not build a huge integer range)."""
    return round(duration_s * rate_hz) if math.isfinite(duration_s * rate_hz) else math.inf


def available_memory_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (None where it cannot be read)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def existing_ancestor(path: str | os.PathLike) -> Path:
    """The path itself or its nearest parent that exists (where a new file or folder would go)."""
    p = Path(os.path.abspath(os.fspath(path)))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def free_disk_bytes(path: str | os.PathLike) -> tuple[int | None, Path]:
    """Free bytes of the file system that ``path`` (or the folder it would be created in) is on."""
    free, _, where = disk_space(path)
    return free, where


def disk_space(path: str | os.PathLike) -> tuple[int | None, int | None, Path]:
    """(free bytes, size in bytes, the folder asked) of the file system ``path`` would go to."""
    where = existing_ancestor(path)
    if not where.is_dir():
        where = where.parent
    try:
        usage = shutil.disk_usage(where)
    except OSError:
        return None, None, where
    return usage.free, usage.total, where


def disk_reserve_bytes(total: int | None) -> int:
    """What a run leaves free on a file system of ``total`` bytes: :data:`DISK_RESERVE_BYTES`, or a
    tenth of a file system smaller than ten times that (an 8 MiB tmpfs keeps 0.8 MiB, not 64)."""
    if total is None or total <= 0:
        return DISK_RESERVE_BYTES
    return int(min(DISK_RESERVE_BYTES, DISK_RESERVE_FRACTION * total))


def _reserve_text(reserve: int) -> str:
    return "64 MiB" if reserve == DISK_RESERVE_BYTES else human_bytes(reserve)


def _too_little_disk(estimate: float, free: int, reserve: int, where: Path, what: str, before: str = "") -> str:
    """The refusal of a file or bag larger than the free space less the reserve: both stated."""
    return (f"{what} would take about {human_bytes(estimate)}{before}, more than can be used: "
            f"{human_bytes(free)} free in {where}, less a reserve of {_reserve_text(reserve)} kept free "
            f"({RESERVE_RULE})")


@dataclass(frozen=True)
class Budget:
    """The soft limits in force (``allow_large`` lifts them all); defaults: the module's constants."""

    allow_large: bool = False
    max_steps: int = field(default_factory=lambda: MAX_STEPS)
    max_memory_bytes: float = field(default_factory=lambda: MAX_MEMORY_BYTES)
    max_bag_bytes: float = field(default_factory=lambda: MAX_BAG_BYTES)
    max_loop_order: int = field(default_factory=lambda: MAX_LOOP_ORDER)


def _refuse(key: str, message: str, *, soft: bool) -> ConfigError:
    return ConfigError(f"{message}{f'; {LIFT}' if soft else ''}", source="argument", key=key)


# ----------------------------------------------------------------------------------------------
# steps


def check_steps(duration_s: float, rate_hz: float, budget: Budget | None = None, *,
                names: tuple[str, str] = ("--duration", "--rate"), per_step_bytes: float | None = None,
                what: str = "") -> float:
    """The run's step count; ConfigError when it is beyond the budget.

    ``per_step_bytes`` (memory or bag per step) only adds the estimate to the message.
    """
    budget = budget or Budget()
    steps = steps_of(duration_s, rate_hz)
    key = f"{names[0]} {duration_s:g} s at {names[1]} {rate_hz:g} Hz"
    if not math.isfinite(steps) or steps > 2**53:
        raise _refuse(key, f"{_count(steps)} steps cannot be counted", soft=False)
    if steps > budget.max_steps and not budget.allow_large:
        extra = f" (about {human_bytes(steps * per_step_bytes)} {what})" if per_step_bytes else ""
        raise _refuse(key, f"{_count(steps)} steps{extra}, more than the limit of {_count(budget.max_steps)} steps",
                      soft=True)
    return steps


# ----------------------------------------------------------------------------------------------
# offline run (simulate): memory and the .npz file


def simulate_memory_bytes(steps: float, n_inputs: int, n_outputs: int, n_contacts: int,
                          n_actuators: int = 0, delay_steps: int = 1) -> float:
    """Peak memory of ``engine.simulate``: the input and output matrices, the time vector, the
    road samples and their temporaries (three copies of z and dz/dt per contact), the commands in
    flight, and a margin of a few sample vectors for the summary."""
    per_step = 8.0 * (n_inputs + n_outputs + 1 + 6 * n_contacts + 4)
    in_flight = delay_steps * (_PYTHON_ARRAY_BYTES + 8 * n_actuators)
    return steps * per_step + in_flight


def npz_bytes(steps: float, n_inputs: int, n_outputs: int) -> float:
    """Upper bound of an .npz of the run (uncompressed: ``t`` plus one array per name)."""
    return 8.0 * steps * (1 + n_inputs + n_outputs) + 1000.0 * (n_inputs + n_outputs)


def check_memory(estimate: float, budget: Budget | None = None, *, key: str, what: str) -> None:
    """Refuse an estimate beyond the budget (soft) or beyond the memory available (hard)."""
    budget = budget or Budget()
    available = available_memory_bytes()
    if available is not None and estimate > available:
        raise _refuse(key, f"{what} needs about {human_bytes(estimate)} of memory, more than the "
                           f"{human_bytes(available)} available", soft=False)
    if estimate > budget.max_memory_bytes and not budget.allow_large:
        raise _refuse(key, f"{what} needs about {human_bytes(estimate)} of memory, more than the limit of "
                           f"{human_bytes(budget.max_memory_bytes)}", soft=True)


def check_disk(estimate: float, path: str | os.PathLike, *, key: str, what: str,
               budget: Budget | None = None, soft_limit: float | None = None) -> None:
    """Refuse a file or bag larger than the free space where it goes (hard) or than ``soft_limit``."""
    budget = budget or Budget()
    free, total, where = disk_space(path)
    reserve = disk_reserve_bytes(total)
    if free is not None and estimate + reserve > free:
        raise _refuse(key, _too_little_disk(estimate, free, reserve, where, what), soft=False)
    if soft_limit is not None and estimate > soft_limit and not budget.allow_large:
        raise _refuse(key, f"{what} would take about {human_bytes(estimate)}, more than the limit of "
                           f"{human_bytes(soft_limit)}", soft=True)


def check_simulate(duration_s: float, rate_hz: float, *, n_inputs: int, n_outputs: int, n_contacts: int,
                   n_actuators: int = 0, delay_steps: int = 1, out: str | os.PathLike | None = None,
                   budget: Budget | None = None) -> float:
    """Every limit of an offline run (what the machine has first, then the budget); returns the
    step count."""
    budget = budget or Budget()
    steps = check_steps(duration_s, rate_hz, Budget(allow_large=True))  # only: can it be counted
    key = f"--duration {duration_s:g} s at --rate {rate_hz:g} Hz"
    check_memory(simulate_memory_bytes(steps, n_inputs, n_outputs, n_contacts, n_actuators, delay_steps),
                 budget, key=key, what=f"the run ({_count(steps)} steps of {n_inputs + n_outputs} signals)")
    if out is not None:
        check_disk(npz_bytes(steps, n_inputs, n_outputs), out, key=f"--out {os.fspath(out)}",
                   what="the .npz file", budget=budget)
    per_step = simulate_memory_bytes(1, n_inputs, n_outputs, n_contacts)
    return check_steps(duration_s, rate_hz, budget, per_step_bytes=per_step, what="of memory")


# ----------------------------------------------------------------------------------------------
# actuator delay and the stability check


def loop_order(n_plant_states: int, n_controller_states: int, n_actuators: int, delay_steps: int) -> int:
    """States of the closed loop with the commands in flight (``ride_sim.core.lti.assemble_closed_loop``)."""
    if n_actuators == 0:
        return n_plant_states
    return n_plant_states + n_controller_states + n_actuators * delay_steps


def eig_memory_bytes(order: int) -> float:
    """Memory of the stability check of a loop of ``order`` states (A, the complex left
    eigenvectors, LAPACK's copies and workspace)."""
    return 48.0 * order * order


def check_delay(delay_steps: int, steps: float, order: int | None, budget: Budget | None = None, *,
                key: str = "--actuator-delay", hard_only: bool = False) -> None:
    """A delay longer than the run, or a closed loop too large to check, is refused.

    ``order`` is the closed loop's state count (None: the loop is not checked, no matrix built).
    ``hard_only`` checks only what the machine cannot do (for library calls with no budget).
    """
    budget = budget or Budget()
    option = f"{key} {delay_steps}"
    if delay_steps > steps:
        raise _refuse(option, f"longer than the run ({_count(steps)} steps): no command would ever act",
                      soft=False)
    if order is None:
        return
    memory = eig_memory_bytes(order)
    available = available_memory_bytes()
    if available is not None and memory > available:
        raise _refuse(option, f"the closed loop has {_count(order)} states; its stability check needs about "
                              f"{human_bytes(memory)} of memory, more than the {human_bytes(available)} available",
                      soft=False)
    if not hard_only and order > budget.max_loop_order and not budget.allow_large:
        raise _refuse(option, f"the closed loop has {_count(order)} states (about {human_bytes(memory)} and "
                              f"minutes of eigenvalues for its stability check), more than the limit of "
                              f"{_count(budget.max_loop_order)}", soft=True)


NO_LOOP = (None, "", "passive", "none", "external")  # controllers whose loop is not built here


def check_delay_for_model(model, controller_name: str | None, delay_steps: int, steps: float,
                          budget: Budget | None = None, *, hard_only: bool = False) -> None:
    """:func:`check_delay` before the controller is built (an LQR designed for the delay solves a
    Riccati equation of the loop's size; the stability check takes its eigenvalues). Upper bound
    of the loop: the model's states and every actuator, no controller states."""
    order = None if controller_name in NO_LOOP else \
        loop_order(2 * int(model.n_dof), 0, len(model.actuators), delay_steps)
    check_delay(delay_steps, steps, order, budget, hard_only=hard_only)


# ----------------------------------------------------------------------------------------------
# co-simulation: the bag


@dataclass(frozen=True)
class StreamTopic:
    """One recorded stream: its message size in bytes and how many messages per step."""

    name: str
    message_bytes: int
    per_step: float


def joint_state_bytes(names: Sequence[str], fields: Iterable[str]) -> int:
    """The exact CDR size of a sensor_msgs/JointState with these names and filled fields."""
    from ride_sim.wire.cdr import JointStateEncoder

    return JointStateEncoder(list(names), tuple(fields)).size


def stream_topics(*, dof_names: Sequence[str], outputs_names: Sequence[str], sensor_names: Sequence[str],
                  contact_names: Sequence[str], actuator_names: Sequence[str],
                  clock_period_steps: int = 1, road_block_samples: int = 1,
                  state_block_samples: int = 1) -> list[StreamTopic]:
    """The per-step topics of a run (see ``ride_sim.wire.topics``), with their message sizes."""
    from ride_sim.wire.cdr import TrajectoryBlockEncoder

    def block_bytes(names: Sequence[str], fields: tuple[str, ...], samples: int) -> int:
        zeros = np.zeros((samples, len(names)))
        return len(TrajectoryBlockEncoder(list(names), fields).encode(0, [0] * samples, *([zeros] * len(fields))))

    road = max(int(road_block_samples), 1)
    state = max(int(state_block_samples), 1)
    topics = [
        StreamTopic("/clock", 12, 1.0 / max(int(clock_period_steps), 1)),
        StreamTopic("/ride_sim/road", block_bytes(contact_names, ("positions", "velocities"), road), 1.0 / road),
        StreamTopic("/ride_sim/state", block_bytes(dof_names, ("positions", "velocities", "accelerations"), state),
                    1.0 / state),
        StreamTopic("/ride_sim/outputs", block_bytes(outputs_names, ("positions",), state), 1.0 / state),
        StreamTopic("/ride_sim/sensors", joint_state_bytes(sensor_names, ("position",)), 1.0),
    ]
    if actuator_names:
        topics.append(StreamTopic("/ride_sim/actuator/commands", joint_state_bytes(actuator_names, ("effort",)), 1.0))
    return topics


def bag_bytes_per_step(topics: Iterable[StreamTopic], storage: str = "mcap") -> float:
    overhead = STORAGE_OVERHEAD_BYTES.get(storage, max(STORAGE_OVERHEAD_BYTES.values()))
    return sum(t.per_step * (t.message_bytes + overhead) for t in topics)


def bag_bytes(steps: float, topics: Iterable[StreamTopic], storage: str = "mcap") -> float:
    """Estimated size of a run's bag: every stream message plus a fixed part (configuration,
    diagnostics, metadata, the storage's own index) of 1 MB."""
    return steps * bag_bytes_per_step(topics, storage) + 1e6


def check_bag(steps: float, topics: Sequence[StreamTopic], bag: str | os.PathLike, *, storage: str = "mcap",
              budget: Budget | None = None, key: str | None = None, reserved: float = 0.0) -> float:
    """Refuse a bag beyond the budget or the free space at its folder; returns the estimate.

    ``reserved``: bytes other bags of the same command will take on the same file system first.
    """
    budget = budget or Budget()
    estimate = bag_bytes(steps, topics, storage)
    key = key or f"--bag {os.fspath(bag)}"
    free, total, where = disk_space(bag)
    reserve = disk_reserve_bytes(total)
    what = f"the bag ({_count(steps)} steps, {human_bytes(bag_bytes_per_step(topics, storage))} per step)"
    if free is not None and reserved + estimate + reserve > free:
        before = f" after {human_bytes(reserved)} for the runs before it" if reserved else ""
        raise _refuse(key, _too_little_disk(estimate, free, reserve, where, what, before), soft=False)
    if estimate > budget.max_bag_bytes and not budget.allow_large:
        raise _refuse(key, f"{what} would take about {human_bytes(estimate)}, more than the limit of "
                           f"{human_bytes(budget.max_bag_bytes)}", soft=True)
    return estimate
