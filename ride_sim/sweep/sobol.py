"""``ride-sim sweep sobol``: Sobol sensitivity indices (SALib) of a sweep file's range axes.

Each range axis is one input, uniform on its range (log-uniform with ``scale: log``: SALib samples
the unit interval and :meth:`~ride_sim.sweep.spec.Axis.from_unit` maps it, as the file's own
``lhs`` and ``sobol`` sampling do). SALib's Saltelli scheme (``SALib.sample.sobol.sample``, a
scrambled, seeded Sobol' sequence; no second-order indices) gives ``N * (D + 2)`` designs for
``N`` base samples and ``D`` axes. Every design runs on every operating condition and road
realisation of the file, as a design of ``sweep run`` does (its cases through
:func:`ride_sim.sweep.evaluate.run_chunk`, on the sweep's Dask cluster), and its output is the
file's ``aggregate`` over the conditions of each metric, by the code ``sweep report`` ranks with
(:func:`ride_sim.sweep.optimise.aggregate_rows`). SALib's ``analyze`` then gives, per metric and
axis, the first-order index S1 (the share of the output's variance that axis explains alone) and
the total index ST (its share with all its interactions), each with the half-width of its 95 %
bootstrap confidence interval (seeded resamples).

Listed axes are not inputs: each must have one value (held there). A metric that does not vary
over the designs, or that some design has no value of (no ok case in some condition), has no
indices (NaN, with the reason).

Written to DIR: ``sobol.csv`` (metric, axis, S1, S1_conf, ST, ST_conf, note), ``sobol.png`` (bars
with their confidence intervals) and ``cases.parquet`` (every case's row, a sweep result with a
``sample`` column, the design's row of the Saltelli matrix: ``sweep report``, ``best`` and
``export`` read it).
"""

from __future__ import annotations

import csv
import os
import shutil
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.sweep.spec import SweepSpec

#: Metrics whose indices are computed (the report's aggregated metrics).
SOBOL_METRICS = (
    "head_a_w_m_s2",
    "tyre_load_ratio_rms",
    "suspension_travel_rms_m",
    "tyre_load_ratio_peak",
    "suspension_travel_peak_m",
    "liftoff_s",
    "actuator_force_peak_n",
    "actuator_power_peak_w",
)
FILES = ("sobol.csv", "sobol.png", "cases.parquet")
INDEX_NAMES = ("S1", "S1_conf", "ST", "ST_conf")
SHOWN = ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_peak_m")  # in the figure
DEFAULT_SAMPLES = 64
RESAMPLES = 100  # bootstrap resamples of the confidence intervals
CONFIDENCE = 0.95


def inputs_of(spec: SweepSpec) -> list[Any]:
    """The range axes of ``spec`` (the inputs); ConfigError when there is none or a listed axis has
    more than one value."""
    ranges = [a for a in spec.axes if a.is_range]
    if not ranges:
        raise ConfigError(
            "no range axis ({min:, max:}): Sobol indices are of range axes",
            source=spec.source,
            key="axes",
        )
    for a in spec.axes:
        if not a.is_range and len(a.values) > 1:
            raise ConfigError(
                f"a listed axis is held at one value for Sobol indices; it has {len(a.values)} "
                "(give one value, or a range)",
                source=spec.source,
                key=f"axes.{a.key}",
            )
    return ranges


def problem_of(spec: SweepSpec) -> dict[str, Any]:
    """SALib's problem: one input on [0, 1] per range axis (mapped onto it by ``from_unit``)."""
    axes = inputs_of(spec)
    return {
        "num_vars": len(axes),
        "names": [a.key for a in axes],
        "bounds": [[0.0, 1.0]] * len(axes),
    }


def check_samples(samples: int) -> None:
    """``--samples``: a power of 2, >= 2 (the balance of the Sobol' sequence Saltelli uses)."""
    if samples < 2 or samples & (samples - 1):
        raise ConfigError(f"must be a power of 2 (2, 4, 8, ...), got {samples}", key="--samples")


def saltelli_unit(problem: dict[str, Any], samples: int, seed: int) -> np.ndarray:
    """(samples * (D + 2), D) points of [0, 1)^D: SALib's Saltelli matrix, scrambled and seeded."""
    import warnings

    from SALib.sample import sobol as sobol_sample

    with warnings.catch_warnings():
        warnings.simplefilter(
            "ignore"
        )  # its note on skip_values: the scrambled sequence needs none
        return np.asarray(
            sobol_sample.sample(
                problem, samples, calc_second_order=False, scramble=True, seed=seed
            ),
            dtype=float,
        )


def indices(problem: dict[str, Any], y: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """SALib's first-order and total indices of the outputs ``y`` (one per Saltelli row) with the
    half-widths of their 95 % bootstrap confidence intervals: ``S1, S1_conf, ST, ST_conf``,
    each of shape (D,)."""
    import warnings

    from SALib.analyze import sobol as sobol_analyze

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = sobol_analyze.analyze(
            problem,
            np.asarray(y, dtype=float),
            calc_second_order=False,
            num_resamples=RESAMPLES,
            conf_level=CONFIDENCE,
            print_to_console=False,
            seed=seed,
        )
    return {k: np.asarray(r[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")}


@dataclass
class SobolSummary:
    """What one ``sweep sobol`` did."""

    designs: int = 0
    cases: int = 0
    where: str = ""
    wall_s: float = 0.0
    rows: list[dict[str, Any]] = field(default_factory=list)  # the CSV's rows


def _figure(rows: list[dict[str, Any]], axes: Sequence[str], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    fig, axs = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics) + 1, 3.8), squeeze=False)
    x = np.arange(len(axes))
    for ax, m in zip(axs[0], metrics):
        mine = [r for r in rows if r["metric"] == m]
        for k, (name, dx) in enumerate((("S1", -0.18), ("ST", 0.18))):
            ax.bar(
                x + dx,
                [r[name] for r in mine],
                width=0.36,
                yerr=[r[f"{name}_conf"] for r in mine],
                capsize=3,
                label=name,
                color=("tab:blue", "tab:orange")[k],
            )
        ax.set_xticks(x)
        ax.set_xticklabels(
            [a if len(a) <= 26 else ".".join(a.split(".")[-2:]) for a in axes],
            rotation=30,
            ha="right",
            fontsize=7,
        )
        ax.set_title(m, fontsize=8)
        ax.set_ylim(-0.1, 1.1)
        ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=7)
    axs[0][0].set_ylabel("Sobol index (95 % CI)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "sobol.png", dpi=110)
    plt.close(fig)


def run_sobol(
    spec: SweepSpec,
    out: Path,
    *,
    samples: int,
    seed: int = 0,
    scheduler: str | None = None,
    n_workers: int | None = None,
    serial: bool = False,
    overwrite: bool = False,
    stream: TextIO | None = sys.stderr,
) -> SobolSummary:
    """Sample, run and analyse (see the module docstring); write DIR's files.

    Args:
        spec: the checked sweep file (:func:`ride_sim.sweep.check.load_sweep`).
        out: the folder for the files (created; written only once everything is done).
        samples: SALib's base sample count ``N`` (a power of 2).
        seed: the seed of the scrambled sequence and of the bootstrap.
        scheduler: an existing Dask scheduler, else a LocalCluster (``n_workers``), or ``serial``.
        overwrite: replace the files of an earlier run in ``out``.
        stream: progress lines (None: quiet).

    Returns:
        The summary, with the CSV's rows.

    Raises:
        ConfigError: no range axis, a listed axis with several values, a bad sample count, the
            files exist without ``overwrite``, ``out`` is a file.
    """
    from ride_sim.sweep.optimise import TrialStore, aggregate_rows, cases_per_design, design_runner

    check_samples(samples)
    problem = problem_of(spec)
    axes = inputs_of(spec)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"'{out}' is a file, not a folder", key="--out")
    existing = [f for f in FILES if os.path.lexists(out / f)]
    if existing and not overwrite:
        raise ConfigError(
            f"'{out / existing[0]}' exists (use --overwrite to replace it)", key="--out"
        )
    import pyarrow as pa

    unit = saltelli_unit(problem, samples, seed)
    held = {a.key: a.values[0] for a in spec.axes if not a.is_range}
    designs = []
    for j in range(unit.shape[0]):
        values = dict(held)
        values.update(
            {a.key: float(a.from_unit(np.array([unit[j, i]]))[0]) for i, a in enumerate(axes)}
        )
        designs.append({k: values[k] for k in spec.axis_keys})
    per = cases_per_design(spec)
    summary = SobolSummary(designs=len(designs), cases=len(designs) * per)
    t0 = time.perf_counter()
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    made = [p for p in reversed(out.parents) if not p.exists()]
    try:
        for p in made:
            p.mkdir()
        tmp.mkdir()
        store = TrialStore(tmp / "cases.parquet", spec, [pa.field("sample", pa.int64())],
                           "ride_sim.sobol")
        with design_runner(spec, scheduler=scheduler, n_workers=n_workers,
                           serial=serial) as (runner, where):
            summary.where = where
            if stream is not None:
                stream.write(f"ride-sim: sobol '{spec.name}': {len(designs):,} designs ({samples} "
                             f"x ({len(axes)} axes + 2)) x {per} case(s); {where}\n")
                stream.flush()
            results = runner.run([(v, j * per) for j, v in enumerate(designs)])
        agg = np.full((len(designs), len(SOBOL_METRICS)), np.nan)
        for j, rows in enumerate(results):
            a = aggregate_rows(spec, rows, store.schema, SOBOL_METRICS)
            agg[j] = [a[m] for m in SOBOL_METRICS]
            store.write_part([{**r, "sample": j} for r in rows])
        summary.rows = _analyse(problem, [a.key for a in axes], agg, seed)
        _write_csv(summary.rows, tmp / "sobol.csv")
        _figure([r for r in summary.rows if r["metric"] in SHOWN], [a.key for a in axes], tmp,
                f"'{spec.name}': Sobol indices of the {spec.aggregate} over "
                f"{len(spec.conditions)} condition(s), {len(designs)} designs")
        store.info = {"samples": samples, "seed": seed, "second_order": False,
                      "inputs": [a.key for a in axes], "held": held, "resamples": RESAMPLES,
                      "confidence": CONFIDENCE}
        store.run_info = {"mode": "sobol", "where": summary.where,
                          "wall_s": round(time.perf_counter() - t0, 3)}
        store.finalise(keep_old=False)
        out.mkdir(exist_ok=True)
        for name in FILES:
            os.replace(tmp / name, out / name)
        shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in reversed(made):
            if p.exists() and any(p.iterdir()):
                break
            p.rmdir()
        raise
    summary.wall_s = time.perf_counter() - t0
    return summary


def _analyse(problem: dict[str, Any], axes: list[str], agg: np.ndarray,
             seed: int) -> list[dict[str, Any]]:
    """The CSV's rows: per metric of :data:`SOBOL_METRICS` (the columns of ``agg``, one row per
    design) and axis, its indices, or NaN with the reason."""
    rows = []
    for k, m in enumerate(SOBOL_METRICS):
        y = agg[:, k]
        note = ""
        if not np.all(np.isfinite(y)):
            note = f"no indices: {int(np.count_nonzero(~np.isfinite(y)))} design(s) without a value"
        elif not np.ptp(y) > 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            note = "no indices: the metric does not vary over the designs"
        nan = np.full(len(axes), np.nan)
        r = indices(problem, y, seed) if not note else {n: nan for n in INDEX_NAMES}
        for i, a in enumerate(axes):
            rows.append({"metric": m, "axis": a, **{n: float(r[n][i]) for n in INDEX_NAMES},
                         "note": note})
    return rows


def _write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric", "axis", *INDEX_NAMES, "note"])
        for r in rows:
            w.writerow([r["metric"], r["axis"], *(repr(r[n]) for n in INDEX_NAMES), r["note"]])


def read_indices(path: Path) -> list[dict[str, Any]]:
    """``sobol.csv`` back as dicts (floats for the indices)."""
    with Path(path).open(newline="") as f:
        return [
            {**r, **{n: float(r[n]) for n in ("S1", "S1_conf", "ST", "ST_conf")}}
            for r in csv.DictReader(f)
        ]
