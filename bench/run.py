"""ride_sim benchmarks (issue 7): ``make bench`` runs ``bench/run.py --out bench/RESULTS.md``.

Every figure is measured next to its reference in the same run, on this machine, with the load
at the time, and every section checks that what it timed is correct (a wrong result raises and
the run exits 1). The output file is generated whole (header, machine, commit, targets, every
section's figures): it holds the latest run only, and the design notes the figures led to are in
bench/DESIGN_NOTES.md. Sections, in order:

    offline   1. offline engine vs scipy.signal.lsim / dlsim and python-control, per-step speed
    batch     2. 1,000 ISO 8608 class C realisations with every metric, on both cores
    lockstep  3. co-simulation lockstep throughput vs a bare rclpy ping-pong, and the levers
    realtime  4. realtime mode at 1 kHz (60 s) and 2 kHz: deadline misses, latency
    bags      5. bag write/read throughput, analysing a 60 s, 1 kHz bag
    scaling   6. steps/s and offline time against model size and rate
    analysis_stream 7. ride-sim analyse of 5-60 min bags: peak memory and time against length
    sweep     8. ride-sim sweep: 10,000 quarter-car cases serially and on a LocalCluster of 1 and 2 workers
    cli       9. ride-sim start-up: --help, every subcommand's --help and model list against python -c pass

    .venv/bin/python bench/run.py --out bench/RESULTS.md           # everything (RESULTS.md's header
                                                                    # says how long the last run took)
    .venv/bin/python bench/run.py --quick                           # smoke check, short runs
    .venv/bin/python bench/run.py --only lockstep,realtime --out /tmp/r.md
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

_HERE = Path(__file__).resolve().parent
# run as a script: import the sections as the package ``bench`` from the repository root, and
# keep bench/ itself off sys.path (its module names must not shadow installed ones)
if sys.path and Path(sys.path[0]).resolve() == _HERE:
    sys.path[0] = str(_HERE.parent)
elif str(_HERE.parent) not in sys.path:
    sys.path.insert(0, str(_HERE.parent))

from bench import common  # noqa: E402

SECTIONS = ("offline", "batch", "lockstep", "realtime", "bags", "scaling", "analysis_stream", "sweep", "cli")
TITLES = {
    "offline": "1. Offline engine (quarter_car, 10 s at 1 kHz)",
    "batch": "2. Batch: 1,000 ISO 8608 class C realisations with every metric",
    "lockstep": "3. Co-simulation lockstep throughput",
    "realtime": "4. Realtime mode",
    "bags": "5. Bags: write, read, analyse",
    "scaling": "6. Scaling with model size and rate",
    "analysis_stream": "7. Analysis that streams: memory and time against the bag's length",
    "sweep": "8. Sweep: 10,000 quarter-car cases, serial and on Dask",
    "cli": "9. Command line start-up",
}


def _module(name: str):
    import importlib

    return importlib.import_module(f"bench.{ {'bags': 'bagio', 'cli': 'cli_startup'}.get(name, name) }")


def _parse(argv):
    p = argparse.ArgumentParser(description="ride_sim benchmarks; writes the figures next to their references.")
    p.add_argument("--out", type=Path, help="write the results (Markdown) here, e.g. bench/RESULTS.md")
    p.add_argument("--quick", action="store_true", help="short durations: a smoke check, not figures to quote")
    p.add_argument("--only", action="append", default=[], metavar="NAME[,NAME]",
                   help=f"run only these sections ({', '.join(SECTIONS)}); repeatable")
    p.add_argument("--retries", type=int, default=2, help="re-measurements when the machine was busy (default 2)")
    p.add_argument("--budget-s", type=float, default=540.0,
                   help="no re-measurement starts after this many seconds (default 540)")
    p.add_argument("--keep", action="store_true", help="keep the work folder (bags, logs)")
    p.add_argument("--sweep-cases", type=int, metavar="N",
                   help="sweep section: N cases instead of the issue's 10,000 (a busy host)")
    args = p.parse_args(argv)
    only = [s.strip() for item in args.only for s in item.split(",") if s.strip()]
    unknown = [s for s in only if s not in SECTIONS]
    if unknown:
        p.error(f"unknown section {unknown[0]!r} (choose from {', '.join(SECTIONS)})")
    args.sections = [s for s in SECTIONS if not only or s in only]
    return args


def render(machine: dict, results: dict, texts: dict, errors: dict, args, started: float, elapsed_s: float) -> str:
    """The whole of RESULTS.md for one run: header, machine, targets, then every section.

    The file holds this run only; what a figure led to, and the measurements behind design
    choices, are in bench/DESIGN_NOTES.md, which the header points to.
    """
    lines = ["# ride_sim benchmarks: the latest run", ""]
    lines += ["<!-- Generated by `make bench` (bench/run.py --out bench/RESULTS.md); do not edit by hand: "
              "the next run overwrites it. -->", ""]
    lines += ["This file is written by `make bench` and holds its latest run only. Why the code is as it is, "
              "how the targets were chosen and the measurements behind those decisions are in "
              "[DESIGN_NOTES.md](DESIGN_NOTES.md); earlier runs are in this file's git history.", ""]
    when = datetime.fromtimestamp(started, timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "bench/run.py " + " ".join(sys.argv[1:])
    lines += [f"- Command: `{cmd.strip()}`" + (" (**--quick: smoke-check durations, not figures to quote**)"
                                               if args.quick else "")]
    lines += [f"- Date: {when}; took {elapsed_s / 60:.1f} min"]
    lines += [f"- Commit: {machine.get('commit', 'unknown')}"]
    skipped = [TITLES[s] for s in SECTIONS if s not in args.sections]
    lines += ["- Sections: " + ("all" if not skipped else
                                ", ".join(TITLES[s].split()[0].rstrip('.') for s in args.sections)
                                + " (the others were not run)")]
    lines += ["- Machine: " + "; ".join(f"{k} {v}" for k, v in machine.items() if k != "commit"), ""]
    lines += ["Every figure was measured in this run next to its reference. *load* is the 1-minute load "
              "average at the end of the measurement; *foreign CPU* is what other processes used meanwhile "
              "(all busy cores in /proc/stat minus this benchmark's own CPU, its child processes included); a "
              f"measurement during which others used more than {common.MAX_FOREIGN_CORES} cores was repeated "
              "and the attempt with the least foreign load kept. Every section checks the results it timed "
              "and fails the run when they are wrong.", ""]
    all_figs = [f for name in args.sections for f in results.get(name, [])]
    targets = [f for f in all_figs if f.met is not None]
    if targets:
        lines += ["## Targets", "", "| # | figure | measured | target | status | load |", "|---|---|---|---|---|---|"]
        for f in targets:
            cells = [f.section.split()[0], f.name, f.measured, f.target, f.status, f.load]
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        lines.append("")
    for name in args.sections:
        lines += [f"## {TITLES[name]}", ""]
        if name in errors:
            lines += ["**FAILED**:", "", "```", errors[name].rstrip(), "```", ""]
        figs = results.get(name, [])
        if figs:
            lines += ["| figure | measured | reference (same run) | target | status | load | notes |",
                      "|---|---|---|---|---|---|---|"]
            for f in figs:
                cells = [f.name, f.measured, f.reference, f.target, f.status, f.load, f.note]
                lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
            lines.append("")
        mod = _module(name)
        doc = (mod.__doc__ or "").strip().split("\n", 1)
        if len(doc) > 1 and doc[1].strip():
            paragraphs = [" ".join(p.split()) for p in doc[1].strip().split("\n\n")]
            lines += ["How it is measured. " + paragraphs[0], ""] + [p + "\n" for p in paragraphs[1:]]
        extra = texts.get(name)
        if extra:
            lines += [extra.strip(), ""]
    return "\n".join(lines).rstrip() + "\n"


def _cell(text: str) -> str:
    """One Markdown table cell: no column separator, no line break."""
    return str(text).replace("|", "/").replace("\n", " ")


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    started = time.time()
    t0 = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="ride_sim_bench_"))
    ctx = common.Context(quick=args.quick, work=work, retries=args.retries,
                         deadline=t0 + args.budget_s, log=lambda s: print(s, flush=True))
    ctx.sweep_cases = args.sweep_cases
    machine = {"host": platform.node() or "unknown", **common.machine()}
    print("machine: " + "; ".join(f"{k} {v}" for k, v in machine.items()), flush=True)
    results: dict = {}
    texts: dict[str, str] = {}
    errors: dict[str, str] = {}
    try:
        for name in args.sections:
            print(f"== {TITLES[name]} (load {os.getloadavg()[0]:.2f})", flush=True)
            s0 = time.monotonic()
            try:
                mod = _module(name)
                out = mod.run(ctx)
                results[name] = out
                text = ctx.artifacts.pop(f"{name}:text", None)
                if text:
                    texts[name] = text
            except Exception:  # noqa: BLE001 - report every section, fail at the end
                errors[name] = traceback.format_exc()
                print(errors[name], file=sys.stderr, flush=True)
            for f in results.get(name, []):
                print(f"  {f.name}: {f.measured} | ref {f.reference} | {f.target} {f.status} | {f.load}", flush=True)
            print(f"   ({time.monotonic() - s0:.0f} s)", flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f"work folder kept: {work}")
    elapsed = time.monotonic() - t0
    report = render(machine, results, texts, errors, args, started, elapsed)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(report)
        print(f"wrote {args.out}")
    else:
        print(report)
    print(f"total {elapsed / 60:.1f} min")
    if errors:
        print(f"FAILED sections: {', '.join(errors)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
