"""The analysis of bags (``ride-sim analyse``): tables, figures and reports from bags alone.

:func:`analyse_bags` reads only the bags (the run configuration, model, road and
controller specifications stored in them, and the recorded signals), prints the tables as
Markdown and, with ``--out``, writes ``analysis.md``, one CSV per table, the figures
(``figures/*.png``) and ``analysis.html`` embedding them. With several bags the first is the
reference ("without") of the side-by-side comparison tables. Definitions:
:mod:`ride_sim.analysis.report_run`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ride_sim.core.errors import ConfigError
from ride_sim.core.files import write_text_atomic


@dataclass
class Analysis:
    analyses: list
    tables: list
    markdown: str
    files: list[Path] = field(default_factory=list)
    figures: list[tuple[Path, str]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def load_analyses(bags: Sequence[str | Path]):
    """One analysis per bag, each read chunk by chunk (memory bounded whatever the bags' length)."""
    from ride_sim.analysis.report_run import analyse_bag, unique_labels

    analyses = [analyse_bag(b) for b in bags]
    for a, label in zip(analyses, unique_labels([a.run for a in analyses])):
        a.label = label
    return analyses


def comparison_table(bags) -> str:
    """Peak and Wk-weighted RMS per body segment side by side, with the % decrease (``run --compare``)."""
    from ride_sim.analysis.report_run import comparison_tables, run_tables

    analyses = load_analyses(bags)
    if len(analyses) < 2:
        return run_tables(analyses)[0].markdown()
    tables = {t.name: t for t in comparison_tables(analyses)}
    return "\n\n".join(tables[name].markdown() for name in ("compare_peak", "compare_a_w"))


def make_figures(analyses, folder: Path, problems: list[str]) -> list[tuple[Path, str]]:
    """Every figure; a figure that fails is reported in ``problems``, never raised."""
    from ride_sim.analysis import figures as fg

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
    from ride_sim.analysis.figures import transmissibility_table
    from ride_sim.analysis.report_run import all_tables
    from ride_sim.analysis.report_summary import analysis_document
    from ride_sim.analysis.report_tables import write_csvs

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
            earlier = set((folder / "figures").glob("*.png"))  # an earlier analysis in this folder
            figs = make_figures(analyses, folder / "figures", problems)  # each replaced whole
            for stale in earlier - {p for p, _ in figs}:  # removed once the new ones are written
                stale.unlink()
        files += write_csvs(tables, folder)
    doc = analysis_document(analyses, tables, figs, problems, title)  # summary first, data in the appendix
    markdown = doc.markdown()
    if out is not None:
        folder = Path(out)
        write_text_atomic(folder / "analysis.md", markdown)
        write_text_atomic(folder / "analysis.html", doc.html())
        files += [folder / "analysis.md", folder / "analysis.html"] + [p for p, _ in figs]
    return Analysis(analyses, tables, markdown, files, figs, problems)
