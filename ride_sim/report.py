"""``ride-sim analyse`` and ``ride-sim report seed``: tables, figures and reports from bags alone.

``analyse BAG [BAG ...] [--out DIR]`` reads only the bags (the run configuration, model, road and
controller specifications stored in them, and the recorded signals), prints the tables as
Markdown and, with ``--out``, writes ``analysis.md``, one CSV per table, the figures
(``figures/*.png``) and ``analysis.html`` embedding them. With several bags the first is the
reference ("without") of the side-by-side comparison tables. Definitions:
:mod:`ride_sim.analysis.report_run`.

``report seed --out DIR`` reruns the seed paper's experiments through the co-simulation and
writes the comparison with the seed's Tables 4-6 (:mod:`ride_sim.analysis.seed`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import console
from .errors import ConfigError


@dataclass
class Analysis:
    analyses: list
    tables: list
    markdown: str
    files: list[Path] = field(default_factory=list)
    figures: list[tuple[Path, str]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def load_analyses(bags: Sequence[str | Path]):
    from .analysis.report_run import analyse_run, unique_labels
    from .analysis.rundata import load_run

    runs = [load_run(b) for b in bags]
    return [analyse_run(r, label) for r, label in zip(runs, unique_labels(runs))]


def comparison_table(bags) -> str:
    """Peak and Wk-weighted RMS per body segment side by side, with the % decrease (``run --compare``)."""
    from .analysis.report_run import comparison_tables, run_tables

    analyses = load_analyses(bags)
    if len(analyses) < 2:
        return run_tables(analyses)[0].markdown()
    tables = {t.name: t for t in comparison_tables(analyses)}
    return "\n\n".join(tables[name].markdown() for name in ("compare_peak", "compare_a_w"))


def make_figures(analyses, folder: Path, problems: list[str]) -> list[tuple[Path, str]]:
    """Every figure; a figure that fails is reported in ``problems``, never raised."""
    from .analysis import figures as fg

    out: list[tuple[Path, str]] = []
    jobs = [("time histories", fg.time_histories), ("PSDs", fg.psds), ("road profile", fg.road_profiles),
            ("comfort bars", fg.comfort_bars)]
    for what, fn in jobs:
        try:
            out += fn(analyses, folder)
        except Exception as exc:  # noqa: BLE001 - a figure must never stop the analysis
            problems.append(f"figure '{what}' failed: {' '.join(str(exc).split())}")
    try:
        figs, notes = fg.transmissibility(analyses, folder)
        out += figs
        problems.extend(notes)
    except Exception as exc:  # noqa: BLE001
        problems.append(f"figure 'transmissibility' failed: {' '.join(str(exc).split())}")
    return out


def analyse_bags(bags: Sequence[str | Path], out: str | Path | None = None, *, figures: bool = True,
                 title: str = "ride-sim analysis") -> Analysis:
    from .analysis.figures import transmissibility_table
    from .analysis.report_run import DEFINITIONS, all_tables
    from .analysis.report_tables import html_figure, html_list, html_page, write_csvs

    if not bags:
        raise ConfigError("give at least one bag", source="argument", key="BAG")
    analyses = load_analyses(bags)
    tables = all_tables(analyses)
    problems: list[str] = []
    try:
        tt = transmissibility_table(analyses)
    except Exception as exc:  # noqa: BLE001
        tt = None
        problems.append(f"transmissibility check failed: {' '.join(str(exc).split())}")
    if tt is not None:
        tables.append(tt)
    figs: list[tuple[Path, str]] = []
    files: list[Path] = []
    if out is not None:
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        if figures:
            for stale in (folder / "figures").glob("*.png"):  # an earlier analysis in this folder
                stale.unlink()
            figs = make_figures(analyses, folder / "figures", problems)
        files += write_csvs(tables, folder)
    md = [f"# {title}", "", "Bags: " + ", ".join(str(a.run.bag) for a in analyses), "",
          "## Definitions", ""] + [f"- {d}" for d in DEFINITIONS] + [""]
    md += [t.markdown() + "\n" for t in tables]
    if problems:
        md += ["## Problems", ""] + [f"- {p}" for p in problems] + [""]
    if figs:
        md += ["## Figures", ""] + [f"![{cap}](figures/{p.name})" for p, cap in figs] + [""]
    markdown = "\n".join(md)
    if out is not None:
        folder = Path(out)
        (folder / "analysis.md").write_text(markdown)
        body = ["<p>Bags: " + ", ".join(str(a.run.bag) for a in analyses) + "</p>", "<h2>Definitions</h2>",
                html_list(DEFINITIONS)]
        body += [t.html() for t in tables]
        if problems:
            body += ["<h2>Problems</h2>", html_list(problems)]
        if figs:
            body += ["<h2>Figures</h2>"] + [html_figure(f"figures/{p.name}", cap) for p, cap in figs]
        (folder / "analysis.html").write_text(html_page(title, body))
        files += [folder / "analysis.md", folder / "analysis.html"] + [p for p, _ in figs]
    return Analysis(analyses, tables, markdown, files, figs, problems)


# ----------------------------------------------------------------------------------------------
# command line


ANALYSIS_FILES = ("analysis.md", "analysis.html")


def check_analysis_out(out: str | Path, overwrite: bool) -> Path:
    """The ``--out`` folder of an analysis: a writable folder (created), not holding an earlier
    analysis unless ``overwrite``."""
    from .paths import output_folder

    folder = Path(out)
    if folder.is_dir() and not overwrite:
        earlier = [name for name in ANALYSIS_FILES if (folder / name).exists()]
        if earlier:
            raise ConfigError(f"'{out}' holds an analysis already ({earlier[0]}; use --overwrite to replace it)",
                              source="argument", key="--out")
    return output_folder(out, option="--out")


def _cmd_analyse(args: argparse.Namespace) -> int:
    from .paths import input_path, write_error

    started = time.perf_counter()
    for bag in args.bags:
        input_path(bag, option="BAG")
    if args.out:
        check_analysis_out(args.out, args.overwrite)
    try:
        result = analyse_bags(args.bags, args.out, figures=not args.no_figures)
    except OSError as exc:  # a write refused after the check (a full disk, a race)
        raise write_error(exc.filename or args.out, exc) from None
    print(result.markdown)
    if args.out:
        print(f"\nwrote {len(result.files)} files to {args.out} (analysis.md, analysis.html, CSVs, "
              f"{len(result.figures)} figures) in {time.perf_counter() - started:.1f} s")
    damaged = [a for a in result.analyses if a.problems]
    for a in damaged:
        console.warning(f"{a.run.bag}: {'; '.join(a.problems)}")
    return 0


def _cmd_report_seed(args: argparse.Namespace) -> int:
    from .analysis.seed import SeedOptions, report_seed

    options = SeedOptions.quick() if args.quick else SeedOptions()
    if args.sine_duration:
        options.sine_duration_s = args.sine_duration
    if args.random_duration:
        options.random_duration_s = args.random_duration
    if args.random_class:
        options.random_road = f"iso8608_{args.random_class.upper()}"
    if args.controllers:
        options.controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    from .cosim import RunInterrupted
    from .paths import output_folder

    output_folder(args.out, option="--out")
    try:
        result = report_seed(args.out, options, reuse=args.reuse, progress=not args.quiet)
    except RunInterrupted as exc:
        console.error(f"report seed: {exc}")
        return 1
    print(result.summary)
    return 0 if result.ok else 1


def add_analysis_commands(sub: Any) -> None:
    from .cli import positive_float

    p = sub.add_parser("analyse", aliases=["analyze"], help="metrics, comparison tables and figures from bags",
                       description="Read only the bag(s): per body segment peak, RMS, ISO 2631-1 weighted a_w, VDV, "
                                   "MTVV, crest factor, comfort label, settling time and overshoot; suspension travel, "
                                   "tyre load and lift-off, actuator force and power, pitch/roll; the run's "
                                   "diagnostics. Several bags: side-by-side tables with the % decrease against the "
                                   "first. --out writes Markdown, CSV, PNG figures and an HTML report.")
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag folder(s) written by ride-sim run (first = reference)")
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
