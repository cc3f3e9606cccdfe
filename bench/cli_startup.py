"""9. Command line start-up: how long ``ride-sim`` takes to answer before it does any work.

Every command is a fresh process, as a user types it: ``ride-sim --help``, ``ride-sim <every
subcommand> --help`` (aliases once) and ``ride-sim model list``, each next to a bare
``python -c pass`` of the same interpreter, interleaved round by round (pass, --help, every
subcommand, model list; then again), so a change of load hits all alike. The figure of each
command is the minimum wall time over the rounds (the least disturbed one; the median is in the
table too) and its ratio to the minimum of ``python -c pass`` of the same run: the ratio is what
the command line adds to starting Python, which the machine's load changes less than the wall
time. Target: ratio <= 5x for every command (and, on a quiet 2-core machine, --help <= 0.3 s,
model list <= 0.5 s). Checked: every command exits 0, every --help prints its usage, model list
names every shipped model.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from .common import Figure, check, fmt_time, load_average

RATIO_TARGET = 5.0
HELP_TARGET_S = 0.3
LIST_TARGET_S = 0.5


def ride_sim() -> str:
    """The console script next to this interpreter (what `make` installs)."""
    return str(Path(sys.executable).parent / "ride-sim")


def subcommands() -> list[tuple[str, ...]]:
    """Every subcommand path of the parser (an alias once: the first name of each parser)."""
    from ride_sim.cli import build_parser

    out: list[tuple[str, ...]] = []

    def walk(parser: argparse.ArgumentParser, prefix: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                seen: set[int] = set()
                for name, sub in action.choices.items():
                    if id(sub) in seen:
                        continue
                    seen.add(id(sub))
                    out.append(prefix + (name,))
                    walk(sub, prefix + (name,))

    walk(build_parser(), ())
    return out


def _time(argv: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=dict(os.environ))
    return time.perf_counter() - t0, proc


def measure(rounds: int) -> dict[str, list[float]]:
    """{command text: wall seconds per round}, every command once per round, interleaved."""
    from ride_sim.core.model import shipped_models

    exe = ride_sim()
    commands: dict[str, list[str]] = {"python -c pass": [sys.executable, "-c", "pass"],
                                      "ride-sim --help": [exe, "--help"]}
    for path in subcommands():
        commands[f"ride-sim {' '.join(path)} --help"] = [exe, *path, "--help"]
    commands["ride-sim model list"] = [exe, "model", "list"]
    times: dict[str, list[float]] = {k: [] for k in commands}
    for k, argv in commands.items():  # warm-up (page cache, .pyc files), and the checks
        _, proc = _time(argv)
        check(proc.returncode == 0, f"{k}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
        if k.endswith("--help"):
            check("usage: ride-sim" in proc.stdout, f"{k}: no usage in its output")
        if k == "ride-sim model list":
            listed = {line.split()[0] for line in proc.stdout.splitlines() if line.strip()}
            check(listed == set(shipped_models()), f"model list named {sorted(listed)}, not {shipped_models()}")
    for _ in range(rounds):
        for k, argv in commands.items():
            wall, proc = _time(argv)
            check(proc.returncode == 0, f"{k}: exit {proc.returncode}")
            times[k].append(wall)
    return times


def run(ctx) -> list[Figure]:
    rounds = 3 if ctx.quick else 7
    section = "9 cli"
    ctx.log(f"    {rounds} rounds of {len(subcommands()) + 3} commands")
    times = measure(rounds)
    load = f"load {load_average()[0]:.2f}"
    base = min(times["python -c pass"])
    ratios = {k: min(v) / base for k, v in times.items()}
    helps = [k for k in times if k.endswith("--help") and k != "ride-sim --help"]
    worst = max(helps, key=lambda k: ratios[k])
    ref = f"python -c pass {fmt_time(base)}"
    figs = []
    for name, key, limit in (("ride-sim --help", "ride-sim --help", HELP_TARGET_S),
                             (f"slowest subcommand --help of {len(helps)} ({worst.removeprefix('ride-sim ')})", worst,
                              HELP_TARGET_S),
                             ("ride-sim model list", "ride-sim model list", LIST_TARGET_S)):
        wall = min(times[key])
        figs.append(Figure(section, name, f"{fmt_time(wall)} ({ratios[key]:.1f}x python -c pass)", ref,
                           f"<= {RATIO_TARGET:g}x (quiet machine: <= {limit:g} s)", ratios[key] <= RATIO_TARGET, load,
                           f"min of {rounds} rounds; median {fmt_time(statistics.median(times[key]))}; "
                           f"{'within' if wall <= limit else 'over'} {limit:g} s here"))
    lines = ["| command | min wall | median wall | ratio to python -c pass (min) |", "|---|---|---|---|"]
    for k, v in times.items():
        lines.append(f"| `{k}` | {fmt_time(min(v))} | {fmt_time(statistics.median(v))} | {ratios[k]:.2f}x |")
    ctx.artifacts["cli:text"] = "Every command of the run:\n\n" + "\n".join(lines)
    return figs
