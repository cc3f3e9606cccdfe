"""Figures of a report (matplotlib, Agg backend, PNG): every function returns [(path, caption)].

Time histories and road profiles draw the analysis' decimated traces (per bucket of samples its
minimum and maximum: the envelope a plot of every sample shows; every sample for records up to
5,000 samples), PSDs the analysis' Welch estimates, so a figure never needs the whole record.

- :func:`time_histories`: one figure per segment, every run overlaid (the seed's figures 7-16:
  passive vs active acceleration of wheel, body, seat, pelvis, torso, viscera, head; pitch velocity
  of the half car);
- :func:`psds`: Welch acceleration PSD of every segment;
- :func:`road_profiles`: the road elevation under every contact;
- :func:`transmissibility`: |a_segment / a_road| and |a_segment / a_seat| from the model's
  transfer functions and, for sine-sweep runs, measured, on the same axes;
- :func:`comfort_bars`: the Wk a_w of seat and human segments, one group of bars per controller,
  with the ISO 2631-1 Annex C bands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ride_sim.analysis import metrics as mt
from ride_sim.analysis import report_transfer as rt
from ride_sim.analysis.report_run import RunAnalysis
from ride_sim.analysis.report_tables import Table

DPI = 100
COLOURS = ["#444444", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    from ride_sim.core.files import atomic_output

    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_output(path) as tmp:  # whole or not at all
            fig.savefig(tmp, dpi=DPI)
    finally:
        _plt().close(fig)


def _safe(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text)


def _colour(i: int) -> str:
    return COLOURS[i % len(COLOURS)]


def time_histories(analyses: Sequence[RunAnalysis], folder: Path) -> list[tuple[Path, str]]:
    """Plot every segment's acceleration and every rotation's velocity against time, all runs.

    Args:
        analyses: the analysed runs.
        folder: where the PNG files go (created; each file whole or not at all).

    Returns:
        (path, caption) of each figure written.
    """
    plt = _plt()
    out = []
    keys: list[tuple[str, str, str]] = []
    for a in analyses:
        for s in a.segments:
            if (s["key"], s["label"], s["unit"]) not in keys:
                keys.append((s["key"], s["label"], s["unit"]))
    series = [(f"{k}.acc", f"{lab} acceleration", unit) for k, lab, unit in keys]
    for a in analyses:
        for x in a.angular:
            item = (f"{x['key']}.vel", f"{x['label']} velocity", "rad/s")
            if item not in series:
                series.append(item)
    names = " vs ".join(a.label for a in analyses)
    for signal, title, unit in series:
        fig, ax = plt.subplots(figsize=(9, 3.6))
        for i, a in enumerate(analyses):
            trace = a.traces.get(signal)
            if trace is None:
                continue
            ax.plot(*trace, color=_colour(i), lw=0.9 if i == 0 else 0.8, label=a.label, alpha=0.9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{signal.rsplit('.', 1)[1]} ({unit})")
        ax.set_title(f"{title}: {names}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        path = folder / f"time_{_safe(signal)}.png"
        _save(fig, path)
        out.append((path, f"Time history of the {title} ({unit}): {names}"))
    return out


def psds(analyses: Sequence[RunAnalysis], folder: Path) -> list[tuple[Path, str]]:
    """Plot every segment's acceleration PSD, all runs on the same axes.

    Args:
        analyses: the analysed runs.
        folder: where the PNG files go (created; each file whole or not at all).

    Returns:
        (path, caption) of each figure written.
    """
    plt = _plt()
    keys: list[tuple[str, str, str]] = []
    for a in analyses:
        for s in a.segments:
            if (s["key"], s["label"], s["unit"]) not in keys:
                keys.append((s["key"], s["label"], s["unit"]))
    ncol = 3
    nrow = math.ceil(len(keys) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(12, 2.8 * nrow), squeeze=False)
    for ax, (key, label, unit) in zip(axes.flat, keys):
        for i, a in enumerate(analyses):
            psd = a.psds.get(key)
            if psd is None:
                continue
            f, p = psd
            sel = (f >= 0.2) & (f <= 100.0)
            ax.loglog(f[sel], np.maximum(p[sel], 1e-300), color=_colour(i), lw=0.9, label=a.label)
        ax.set_title(label, fontsize=9)
        ax.set_ylabel(f"PSD (({unit})^2/Hz)", fontsize=8)
        ax.grid(True, which="both", alpha=0.25)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("frequency (Hz)", fontsize=8)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(
        "Acceleration PSD (Welch, Hann, 50 % overlap, segments of min(10 s, record))", fontsize=10
    )
    fig.tight_layout()
    path = folder / "psd.png"
    _save(fig, path)
    return [(path, "Acceleration power spectral densities of every segment, every run")]


def road_profiles(analyses: Sequence[RunAnalysis], folder: Path) -> list[tuple[Path, str]]:
    """Plot the road under every contact, once per distinct road (as recorded in the bag).

    Args:
        analyses: the analysed runs.
        folder: where the PNG files go (created; each file whole or not at all).

    Returns:
        (path, caption) of each figure written.
    """
    plt = _plt()
    distinct: list[RunAnalysis] = []
    seen = set()
    for a in analyses:
        key = (a.document.get("road_description"), tuple(a.document.get("contacts") or ()))
        if key not in seen:
            seen.add(key)
            distinct.append(a)
    fig, axes = plt.subplots(len(distinct), 1, figsize=(9, 3.2 * len(distinct)), squeeze=False)
    for ax, a in zip(axes[:, 0], distinct):
        for j, c in enumerate(a.model.contacts):
            trace = a.traces.get(f"road.{c.name}.z")
            if trace is not None:
                ax.plot(
                    trace[0],
                    1000 * trace[1],
                    lw=0.9,
                    color=_colour(j + 1),
                    label=f"contact {c.name}",
                )
        ax.set_ylabel("road elevation (mm)")
        ax.set_title(str(a.document.get("road_description"))[:110], fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    path = folder / "road.png"
    _save(fig, path)
    return [(path, "Road profile under every contact (as recorded in the bag)")]


def transfer_sets(analyses: Sequence[RunAnalysis], f: np.ndarray, notes: list[str]):
    """(label, colour index, Transmissibility) for every distinct loop, plus the sweep estimates."""
    models, measured = [], []
    seen = set()
    for i, a in enumerate(analyses):
        key = (a.document.get("model_name"), repr(a.controller_spec), a.fs)
        if key not in seen:
            seen.add(key)
            try:
                models.append((a.label, i, rt.run_model_transmissibility(a.run, a.model, f)))
            except Exception as exc:  # noqa: BLE001 - a non-linear or unreadable controller: no transfer function
                notes.append(f"{a.label}: no transfer function ({' '.join(str(exc).split())})")
        if rt.is_sweep(a.run):
            try:
                measured.append((a.label, i, rt.sweep_transmissibility(a.run, a.model)))
            except Exception as exc:  # noqa: BLE001 - report it, never stop the analysis
                notes.append(f"{a.label}: no sweep estimate ({' '.join(str(exc).split())})")
    return models, measured


def transmissibility(
    analyses: Sequence[RunAnalysis], folder: Path
) -> tuple[list[tuple[Path, str]], list[str]]:
    """Two figures (road- and seat-referenced); and notes on what could not be drawn."""
    plt = _plt()
    f = np.geomspace(0.3, 40.0, 400)
    notes: list[str] = []
    models, measured = transfer_sets(analyses, f, notes)
    out = []
    for kind, title in (
        ("road", "|a_segment / a_road| (road at the lead contact)"),
        ("seat", "|a_segment / a_seat|"),
    ):
        names: list[str] = []
        for _, _, tr in models + measured:
            for n in getattr(tr, kind):
                if n not in names:
                    names.append(n)
        if not names:
            continue
        ncol = 3
        nrow = math.ceil(len(names) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(12, 2.9 * nrow), squeeze=False)
        for ax, name in zip(axes.flat, names):
            for label, i, tr in models:
                h = getattr(tr, kind).get(name)
                if h is not None:
                    ax.loglog(tr.f_hz, np.abs(h), color=_colour(i), lw=1.2, label=f"{label} (TF)")
            for label, i, tr in measured:
                h = getattr(tr, kind).get(name)
                if h is not None:
                    ax.loglog(
                        tr.f_hz,
                        np.abs(h),
                        "o",
                        ms=2.5,
                        color=_colour(i),
                        mfc="none",
                        label=f"{label} (sweep)",
                    )
                    ax.axvspan(*tr.band_hz, color=_colour(i), alpha=0.04)
            ax.set_title(name, fontsize=9)
            ax.grid(True, which="both", alpha=0.25)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[len(names) :]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("frequency (Hz)", fontsize=8)
        axes.flat[0].legend(fontsize=6)
        fig.suptitle(
            f"Transmissibility {title}: lines = transfer function, markers = sine-sweep run",
            fontsize=10,
        )
        fig.tight_layout()
        path = folder / f"transmissibility_{kind}.png"
        _save(fig, path)
        cap = (
            f"Transmissibility {title} against frequency: model transfer functions (lines) and "
            "sine-sweep "
            "estimates (markers, shaded band = where the sweep is valid)"
        )
        if kind == "seat":
            cap += (
                "; the humans hang on the seat only, so a suspension controller cannot change "
                "these ratios "
                "(only a seat actuator could)"
            )
        out.append((path, cap))
    return out, notes


def comfort_bars(analyses: Sequence[RunAnalysis], folder: Path) -> list[tuple[Path, str]]:
    """Bar chart of the seat's and the human segments' comfort metrics, run by run.

    Args:
        analyses: the analysed runs.
        folder: where the PNG files go (created; each file whole or not at all).

    Returns:
        (path, caption) of each figure written.
        Empty when no run has a seat or human segment.
    """
    plt = _plt()
    names: list[tuple[str, str]] = []
    for a in analyses:
        for b in a.model.bodies:
            if b.group in ("seat", "human") and (b.name, b.label) not in names:
                names.append((b.name, b.label))
    if not names:
        return []
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(analyses) + 3), 4.2))
    width = 0.8 / len(names)
    x = np.arange(len(analyses))
    top = 0.0
    for j, (name, label) in enumerate(names):
        vals = []
        for a in analyses:
            s = a.segment(f"{name}.z")
            vals.append(s["a_w"] if s else np.nan)
        top = max(top, np.nanmax(vals) if np.any(np.isfinite(vals)) else 0.0)
        ax.bar(
            x - 0.4 + (j + 0.5) * width,
            vals,
            width,
            label=label,
            color=COLOURS[(j + 1) % len(COLOURS)],
        )
    for low, _, reaction in mt.COMFORT_BANDS[1:]:
        if low <= max(top * 1.3, 0.4):
            ax.axhline(low, color="#999999", ls="--", lw=0.8)
            ax.text(
                len(analyses) - 0.45,
                low,
                f" {reaction} >= {low:g}",
                fontsize=7,
                va="bottom",
                ha="right",
                color="#555555",
            )
    ax.set_xticks(x, [a.label for a in analyses])
    ax.set_ylabel("ISO 2631-1 Wk a_w (m/s^2)")
    ax.set_title("Ride comfort per controller (Annex C bands dashed)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    path = folder / "comfort.png"
    _save(fig, path)
    return [
        (
            path,
            (
                "Weighted r.m.s. acceleration a_w of the seat and the human segments, per "
                "controller, "
                "against the ISO 2631-1 Annex C comfort bands"
            ),
        )
    ]


def transmissibility_table(analyses: Sequence[RunAnalysis]) -> Table | None:
    """Sweep estimate against the run's own transfer function (None without a sweep run)."""
    sweeps = [a for a in analyses if rt.is_sweep(a.run)]
    if not sweeps:
        return None
    notes: list[str] = []
    _, measured = transfer_sets(sweeps, np.geomspace(0.3, 40.0, 4), notes)
    table = Table(
        "transmissibility",
        "Transmissibility: sine-sweep run against the transfer function",
        [
            "run",
            "ratio",
            "segment",
            "TF peak |T|",
            "TF peak at Hz",
            "sweep peak |T|",
            "sweep peak at Hz",
            "max rel. error",
            "median rel. error",
            "bins",
        ],
    )
    for label, i, tr in measured:
        a = sweeps[i]
        try:
            ref = rt.run_model_transmissibility(a.run, a.model, tr.f_hz)
        except Exception as exc:  # noqa: BLE001 - report it, never stop the analysis
            notes.append(f"{label}: no transfer function ({' '.join(str(exc).split())})")
            continue
        errors = rt.compare(tr, ref)
        for kind in ("road", "seat"):
            for name, h in getattr(tr, kind).items():
                r = getattr(ref, kind)[name]
                e = errors.get(f"{kind}:{name}", {})
                k_tf, k_sw = int(np.argmax(np.abs(r))), int(np.argmax(np.abs(h)))
                table.add(
                    label,
                    f"a/a_{kind}",
                    name,
                    float(abs(r[k_tf])),
                    float(tr.f_hz[k_tf]),
                    float(abs(h[k_sw])),
                    float(tr.f_hz[k_sw]),
                    e.get("max_rel_error"),
                    e.get("median_rel_error"),
                    e.get("bins"),
                )
        table.notes.append(f"{label}: " + "; ".join(tr.notes) + f"; reference: {ref.source}")
    table.notes.append(
        "Relative error = | |T_sweep| - |T_TF| | / |T_TF| per log-spaced frequency bin, over the "
        "bins where |T_TF| >= 5 % of its largest value in the band; peaks are searched in the "
        "sweep's valid band only."
    )
    table.notes.extend(notes)
    return table
