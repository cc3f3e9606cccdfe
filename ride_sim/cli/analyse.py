"""``ride-sim analyse`` (tables, figures and reports from bags alone) and ``ride-sim report seed``
(the seed paper's experiments rerun through the co-simulation)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ride_sim.core import console
from ride_sim.core.errors import ConfigError
from ride_sim.cli.paths import input_path, output_folder, write_error
from ride_sim.cli.common import close_names, positive_float, shipped

ANALYSIS_FILES = ("analysis.md", "analysis.html")


def check_analysis_out(out: str | Path, overwrite: bool) -> Path:
    """The ``--out`` folder of an analysis: a writable folder (or one that can be created: it is,
    once every bag is read), not holding an earlier analysis unless ``overwrite``."""
    folder = Path(out)
    if folder.is_dir() and not overwrite:
        earlier = [name for name in ANALYSIS_FILES if (folder / name).exists()]
        if earlier:
            raise ConfigError(f"'{out}' holds an analysis already ({earlier[0]}; use --overwrite to replace it)",
                              source="argument", key="--out")
    return output_folder(out, option="--out", create=False)  # created once the bags are read (a refused bag: none)


def _is_bag(folder: Path) -> bool:
    """A rosbag2 bag folder: its metadata.yaml or a storage file (what ride_sim.bagio.reader opens)."""
    return (folder / "metadata.yaml").is_file() or any(p.suffix in (".mcap", ".db3") and p.is_file()
                                                       for p in folder.iterdir())


def _recorded_at(bag: Path) -> float:
    meta = bag / "metadata.yaml"  # written when the recorder finishes: runs back to back finish in order
    return (meta if meta.is_file() else bag).stat().st_mtime


def bags_of(paths: list[str]) -> list[str]:
    """The bags to analyse: each path as given, except a folder that is no bag but holds bags (the
    folder of a ``run --compare``), which stands for the bags in it, in the order they were recorded
    (the first is the reference), said first on stdout (stderr keeps an error to its one line)."""
    out: list[str] = []
    for text in paths:
        folder = Path(text)
        if folder.is_dir() and not _is_bag(folder):
            inner = sorted((p for p in folder.iterdir() if p.is_dir() and _is_bag(p)),
                           key=lambda p: (_recorded_at(p), p.name))
            if inner:
                print(f"analyse: {text} holds {len(inner)} bag{'s' if len(inner) > 1 else ''}: "
                      f"{', '.join(p.name for p in inner)} (in the order recorded; the first is the reference: "
                      "give the bags one by one for another order)", flush=True)
                out += [str(p) for p in inner]
                continue
        out.append(text)
    return out


def _cmd_analyse(args: argparse.Namespace) -> int:
    from ride_sim.app import report

    started = time.perf_counter()
    for bag in args.bags:
        input_path(bag, option="BAG")
    args.bags = bags_of(args.bags)
    if args.out:
        check_analysis_out(args.out, args.overwrite)
    try:
        result = report.analyse_bags(args.bags, args.out, figures=not args.no_figures)
    except OSError as exc:  # a write refused after the check (a full disk, a race)
        raise write_error(exc.filename or args.out, exc) from None
    print(result.markdown)
    if args.out:
        print(f"\nwrote {len(result.files)} files to {args.out} (analysis.md, analysis.html, CSVs, "
              f"{len(result.figures)} figures) in {time.perf_counter() - started:.1f} s")
    from ride_sim.analysis.validity import warn_analysed  # a linear tyre in tension: a validity warning

    warn_analysed(result.analyses)
    damaged = [a for a in result.analyses if a.problems]
    for a in damaged:
        console.warning(f"{a.run.bag}: {'; '.join(a.problems)}")
    return 0


def seed_controllers(text: str) -> list[str]:
    """The controllers of ``report seed --controllers C1,C2,...``: shipped names (each names a bag
    folder), each once, passive first; refused in one line before anything is created."""
    known = shipped("controllers")
    names = [c.strip() for c in text.split(",")]
    if not any(names):
        raise ConfigError(f"'{text}' names no controller (give passive,C2,...)", source="argument", key="--controllers")
    if not all(names):
        raise ConfigError(f"'{text}' has an empty controller name", source="argument", key="--controllers")
    for name in names:
        if name not in known:
            raise ConfigError(f"unknown controller '{name}' ({close_names(name, known)}known: {', '.join(known)})", source="argument",
                              key="--controllers")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"'{text}' gives '{twice[0]}' twice", source="argument", key="--controllers")
    if names[0] != "passive":
        raise ConfigError(f"'{text}' must start with passive (the reference)", source="argument", key="--controllers")
    return names


def _cmd_report_seed(args: argparse.Namespace) -> int:
    from ride_sim.app import cosim
    from ride_sim.app.experiments import SeedOptions, report_seed

    options = SeedOptions.quick() if args.quick else SeedOptions()
    if args.sine_duration:
        options.sine_duration_s = args.sine_duration
    if args.random_duration:
        options.random_duration_s = args.random_duration
    if args.random_class:
        options.random_road = f"iso8608_{args.random_class.upper()}"
    if args.controllers is not None:
        options.controllers = seed_controllers(args.controllers)
    output_folder(args.out, option="--out", create=False)  # created by report_seed once it runs
    try:
        result = report_seed(args.out, options, reuse=args.reuse, progress=not args.quiet)
    except cosim.RunInterrupted as exc:
        console.error(f"report seed: {exc}")
        return 1
    print(result.summary)
    return 0 if result.ok else 1


def add_analysis_commands(sub: Any) -> None:
    p = sub.add_parser("analyse", aliases=["analyze"], help="metrics, comparison tables and figures from bags",
                       description="Read only the bag(s): per body segment peak, RMS, ISO 2631-1 weighted a_w, VDV, "
                                   "MTVV, crest factor, comfort label, settling time and overshoot; suspension travel, "
                                   "tyre load and lift-off, actuator force and power, pitch/roll; the run's "
                                   "diagnostics. Several bags: side-by-side tables with the % decrease against the "
                                   "first. --out writes Markdown, CSV, PNG figures and an HTML report.")
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag folder(s) written by ride-sim run (first = reference); "
                                                          "the folder of a run --compare stands for its bags")
    p.add_argument("--out", "-o", metavar="DIR", help="write analysis.md, analysis.html, *.csv and figures/*.png here "
                                                      "(created if missing)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier analysis in the --out folder")
    p.add_argument("--no-figures", action="store_true", help="with --out: tables only, no figures")
    p.set_defaults(func=_cmd_analyse)

    r = sub.add_parser("report", help="reports that run experiments (report seed)",
                       description="Reports built from co-simulation runs.")
    rsub = r.add_subparsers(dest="report_command", required=True, parser_class=type(r))
    s = rsub.add_parser("seed", help="reproduce the seed paper's Tables 4-6 through the co-simulation",
                        description="Run the seed's experiments through the real nodes (quarter car on the seed "
                                    "bump and on an ISO 8608 road, half car on the seed bump; passive, pid_seed, "
                                    "pid_tuned, skyhook, lqr), analyse the bags and write a Markdown + HTML report "
                                    "with the seed's Tables 4-6 next to ours, the assumptions read from the bags and "
                                    "the disagreements explained.")
    s.add_argument("--out", "-o", required=True, metavar="DIR", help="report folder (bags under DIR/bags)")
    s.add_argument("--quick", action="store_true", help="short runs, passive and pid_seed only (for tests)")
    s.add_argument("--sine-duration", type=positive_float, metavar="S", help="bump runs, s (default 5)")
    s.add_argument("--random-duration", type=positive_float, metavar="S", help="random-road runs, s (default 10)")
    s.add_argument("--random-class", choices=list("ABCDEFGH") + list("abcdefgh"), metavar="CLASS",
                   help="ISO 8608 class of the random road (default C)")
    s.add_argument("--controllers", metavar="C1,C2,...", help="controllers to run (default passive,pid_seed,"
                                                              "pid_tuned,skyhook,lqr; passive must be first)")
    s.add_argument("--reuse", action="store_true", help="reuse complete bags already in DIR/bags with the same "
                                                        "configuration instead of running again")
    s.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    s.set_defaults(func=_cmd_report_seed)
