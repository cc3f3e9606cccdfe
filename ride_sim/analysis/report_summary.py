"""The layout of ``ride-sim analyse``'s report (analysis.md and analysis.html): summary first.

1. **Summary**: the question (what was compared: model, road, controllers, and the reference),
   the runs, a_w per body segment with the ISO 2631-1 Annex C comfort class (and the % decrease
   against the reference), the verdict at the seat, the validity warnings (a linear tyre in
   tension), the problems of the analysis (a figure that failed) and the key figure (the comfort
   bars when there are any, else the first figure);
2. **Figures**: every other figure;
3. **Appendix: definitions and data**: the definitions and every data table.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ride_sim.analysis import metrics as mt
from ride_sim.analysis.document import Document
from ride_sim.analysis.report_run import DEFINITIONS, ROTATIONS, RunAnalysis
from ride_sim.analysis.report_tables import Table, percent_decrease

SUMMARY_HEADING = "Summary"
FIGURES_HEADING = "Figures"
APPENDIX_HEADING = "Appendix: definitions and data"
KEY_FIGURE = "comfort.png"


def _road(a: RunAnalysis) -> str:
    doc = a.document
    return str(doc.get("road_description") or (doc.get("run") or {}).get("road"))


def _model(a: RunAnalysis) -> str:
    return str(a.document.get("model_name"))


def question(analyses: Sequence[RunAnalysis]) -> str:
    """What was compared, in one sentence."""
    ref = analyses[0]
    models = list(dict.fromkeys(_model(a) for a in analyses))
    roads = list(dict.fromkeys(_road(a) for a in analyses))
    run = ref.document.get("run") or {}
    tyre = "tyres that can leave the road" if run.get("tyre_lift_off") else "linear tyres"
    what = (
        f"model {', '.join(models)} on road {'; '.join(roads)}, {ref.samples / ref.fs:g} s at "
        f"{ref.fs:g} Hz "
        f"({run.get('mode') or 'lockstep'}, {tyre})"
    )
    if len(analyses) == 1:
        return f"One run: controller {ref.label} on {what}."
    others = ", ".join(a.label for a in analyses[1:])
    unlike = (
        ""
        if len(models) == 1 and len(roads) == 1
        else " WARNING: the runs differ in model or road."
    )
    subject = f"does {others}" if len(analyses) == 2 else f"do the controllers {others}"
    return f"How {subject} change the ride against {ref.label} (the reference), on {what}?" + unlike


def _seat_key(a: RunAnalysis) -> tuple[str, str] | None:
    """The segment ISO 2631-1 assesses comfort at: (key, label), or None.

    The seat (the surface the person sits on), else the first human segment, else the vehicle body.
    """
    for group in ("seat", "human", "vehicle"):
        for b in a.model.bodies:
            if b.group == group and a.segment(f"{b.name}.z"):
                return f"{b.name}.z", b.label
    return None


def a_w_table(analyses: Sequence[RunAnalysis]) -> Table:
    """a_w (Wk / Wd) per translational body segment and run, its comfort class, % decrease."""
    cols = ["segment"]
    for i, a in enumerate(analyses):
        cols += [f"a_w {a.label} m/s^2", f"comfort {a.label}"]
        if i:
            cols.append(f"% decrease {a.label}")
    t = Table("summary_a_w", "ISO 2631-1 weighted r.m.s. a_w per body segment", cols)
    keys: list[tuple[str, str]] = []
    for a in analyses:
        for s in a.segments:
            if s["coord"] not in ROTATIONS and (s["key"], s["label"]) not in keys:
                keys.append((s["key"], s["label"]))
    for key, label in keys:
        segs = [a.segment(key) for a in analyses]
        cells: list = [label]
        body = next(
            (b for a in analyses for b in a.model.bodies if b.name == key.rsplit(".", 1)[0]), None
        )
        assessed = body is None or body.group != "wheel"
        for i, s in enumerate(segs):
            comfort = (
                (s["comfort"] if assessed else "not assessed (no person there)") if s else None
            )
            cells += [s["a_w"] if s else None, comfort]
            if i:
                cells.append(
                    percent_decrease(segs[0]["a_w"] if segs[0] else None, s["a_w"] if s else None)
                )
        t.add(*cells)
    t.notes = [
        "Comfort: ISO 2631-1 Annex C label of a_w; the weightings are defined for the seated "
        "person (on the "
        "wheel and body: for comparison only). % decrease = 100 (reference - run) / reference."
    ]
    return t


def verdict(analyses: Sequence[RunAnalysis]) -> list[str]:
    """The ISO 2631-1 verdict per run, at the seat."""
    out = []
    for a in analyses:
        found = _seat_key(a)
        if found is None:
            out.append(f"{a.label}: no translational body segment to assess")
            continue
        key, label = found
        s = a.segment(key)
        line = (
            f"{a.label}: a_w at the {label} {s['a_w']:.3g} m/s^2 - {s['comfort']} "
            "(ISO 2631-1 Annex C)"
        )
        if s["advised"]:
            over = [
                f"{name} {value:.3g} > {limit:g}"
                for name, value, limit in (
                    ("crest factor", s["crest"], mt.CREST_FACTOR_LIMIT),
                    ("MTVV/a_w", s["mtvv_ratio"], mt.MTVV_RATIO_LIMIT),
                    ("VDV/(a_w T^1/4)", s["vdv_ratio"], mt.VDV_RATIO_LIMIT),
                )
                if value > limit
            ]
            line += (
                f"; {', '.join(over)}: ISO 2631-1 advises the additional methods here (VDV "
                f"{s['vdv']:.3g} "
                f"m/s^1.75, MTVV {s['mtvv']:.3g} m/s^2), as a_w over the record understates a shock"
            )
        out.append(line)
    return out


def analysis_document(
    analyses: Sequence[RunAnalysis],
    tables: Sequence[Table],
    figures: Sequence[tuple[Path, str]],
    problems: Sequence[str],
    title: str = "ride-sim analysis",
) -> Document:
    """The report (module docstring); ``figures``: (path, caption) as written under ``figures/``."""
    doc = Document(title)
    doc.heading(SUMMARY_HEADING)
    doc.paragraph("Question: " + question(analyses))
    doc.bullets(
        [
            f"{'reference: ' if i == 0 and len(analyses) > 1 else ''}{a.label}: {a.samples} "
            "samples "
            f"({a.samples / a.fs:g} s), bag {a.run.bag}"
            + (f"; problems: {'; '.join(a.problems)}" if a.problems else "")
            for i, a in enumerate(analyses)
        ]
    )
    doc.table(a_w_table(analyses))
    doc.heading("Verdict (ISO 2631-1, at the seat)", 3).bullets(verdict(analyses))
    warnings = [f"{a.label}: {w}" for a in analyses for w in a.warnings]
    if warnings:
        doc.heading("Validity warnings", 3).bullets(warnings)
    if problems:
        doc.heading("Problems of the analysis", 3).bullets(problems)
    items = [(f"figures/{p.name}", cap) for p, cap in figures]
    key = [item for item in items if Path(item[0]).name == KEY_FIGURE] or items[:1]
    if key:
        doc.figures(key)
    rest = [item for item in items if item not in key]
    if rest:
        doc.heading(FIGURES_HEADING).figures(rest)
    doc.heading(APPENDIX_HEADING)
    doc.heading("Definitions", 3).bullets(DEFINITIONS)
    for t in tables:
        doc.table(t)
    return doc
