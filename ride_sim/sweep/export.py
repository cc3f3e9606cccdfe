"""``ride-sim sweep export``: a sweep result as an ``xarray.Dataset`` (netCDF on request).

Dimensions (:func:`to_dataset`):

- the design: on a full grid (``sampling: grid`` and every combination of the design axes' values
  present once) one dimension per design axis, named by its key, with its values as coordinate;
  otherwise (``lhs``, ``sobol``, an optimisation's trials, a Sobol study's samples) one dimension
  ``design`` (in case order) with every axis as a coordinate along it (and ``trial``,
  ``trial_state``, ``trial_feasible`` or ``sample`` where the result has them);
- ``condition`` (the sweep file's operating conditions, in order), with coordinates ``road``,
  ``speed_m_s`` (NaN: the road file's own speed), ``weight`` and ``condition_label``;
- ``realisation`` (0 .. n-1), with coordinate ``road_seed``.

Variables: every other column of the result over (design..., condition, realisation): the
metrics (float64; NaN where a case has no value or no row), ``status``, ``message``, ``engine``,
``comfort`` labels (strings; empty where absent) and ``case_id`` (int64; -1 where absent). Per
design also ``aggregate.<metric>``: the sweep file's ``aggregate`` over the conditions of each
metric :data:`ride_sim.sweep.report.METRICS` as ``sweep report`` computes it (NaN where a design has
no ok case in some condition). Rows with status ``repeat`` (an optimisation's repeated trials)
are left out: each design once. The attributes hold the sweep file (``ride_sim.sweep``), its
digest, the ride_sim version and the aggregate.

netCDF: the first installed of netCDF4, h5netcdf (netCDF-4 files) or scipy (netCDF-3 64-bit
offset; no 64-bit integers: case ids and road seeds must fit 32 bits, else the export is refused
with the reason).
"""

from __future__ import annotations

import importlib.util
import math
import os
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from ride_sim.core.config import safe_load_text
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.sweep.results import read_metadata, read_result
from ride_sim.sweep.spec import SweepSpec, parse_sweep

#: Result columns that index the cases (dimensions and coordinates), not variables.
KEY_COLUMNS = (
    "condition",
    "weight",
    "realisation",
    "road_seed",
    "trial",
    "trial_state",
    "trial_feasible",
    "sample",
)
DESIGN_COORDS = ("trial", "trial_state", "trial_feasible", "sample")
#: netCDF writers tried in order: (xarray engine, module).
ENGINES = (("netcdf4", "netCDF4"), ("h5netcdf", "h5netcdf"), ("scipy", "scipy"))


def spec_of(result: Path) -> tuple[dict[str, str], SweepSpec]:
    """(metadata, sweep file) of a result; ConfigError if it is not a ride-sim sweep result."""
    meta = read_metadata(result)
    if "ride_sim.sweep" not in meta:
        raise ConfigError(
            f"'{result}' is not a ride-sim sweep result (no ride_sim.sweep metadata)", key="RESULT"
        )
    text = meta["ride_sim.sweep"]
    try:
        spec = parse_sweep(safe_load_text(text, str(result)) or {}, source=str(result), text=text)
    except ConfigError as exc:
        raise ConfigError(
            f"'{result}': its sweep file cannot be read by this version ({one_line(exc)})",
            key="RESULT",
        ) from None
    return meta, spec


def _design_layout(spec: SweepSpec, keys: list[tuple], has_extra: bool) -> tuple[bool, list[list]]:
    """Whether the designs form a full grid of the axes, and each axis's values on it."""
    axes = spec.axis_keys
    if not axes:
        return False, []
    values = []
    for j, a in enumerate(spec.axes):
        seen = list(dict.fromkeys(k[j] for k in keys))
        if a.values is not None:
            order = {v: i for i, v in enumerate(a.values)}
            seen.sort(key=lambda v: order.get(v, len(order)))
        else:
            seen.sort()
        values.append(seen)
    grid = (
        spec.method == "grid" and not has_extra and len(keys) == math.prod(len(v) for v in values)
    )
    return grid, values


def to_dataset(result: str | os.PathLike) -> Any:
    """The result at ``result`` as an ``xarray.Dataset`` (see the module docstring).

    Args:
        result: a sweep result (``sweep run``, ``sweep optimise`` or a Sobol study's
            ``cases.parquet``).

    Returns:
        The Dataset: design axes (or ``design``), ``condition`` and ``realisation`` as dimensions,
        metrics as variables.

    Raises:
        ConfigError: not a sweep result, or a column it needs is missing.
    """
    import pyarrow.compute as pc
    import xarray as xr

    from ride_sim.sweep.report import METRICS, designs_of

    path = Path(result)
    meta, spec = spec_of(path)
    table = read_result(path)
    need = ["case_id", "status", *spec.axis_keys, "condition", "realisation"]
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise ConfigError(
            f"'{path}' has no column '{missing[0]}': not a result of its own sweep file",
            key="RESULT",
        )
    table = table.filter(pc.not_equal(table.column("status"), "repeat"))
    cols = table.to_pydict()
    n_rows = table.num_rows
    axes = spec.axis_keys
    extra = [c for c in DESIGN_COORDS if c in cols]
    row_keys = [tuple(cols[a][i] for a in axes) for i in range(n_rows)]
    keys = list(dict.fromkeys(row_keys))
    grid, axis_values = _design_layout(spec, keys, bool(extra))
    n_cond, n_real = len(spec.conditions), spec.realisations
    if grid:
        design_dims = list(axes)
        shape = tuple(len(v) for v in axis_values)
        pos = [{v: i for i, v in enumerate(vals)} for vals in axis_values]
        index_of = {k: tuple(pos[j][k[j]] for j in range(len(axes))) for k in keys}
    else:
        design_dims = ["design"]
        shape = (len(keys),)
        index_of = {k: (i,) for i, k in enumerate(keys)}
    dims = (*design_dims, "condition", "realisation")
    full = (*shape, n_cond, n_real)
    cond = np.asarray(cols["condition"], dtype=np.int64)
    real = np.asarray(cols["realisation"], dtype=np.int64)
    where = (
        tuple(np.array(ix, dtype=np.int64) for ix in zip(*(index_of[k] for k in row_keys)))
        if n_rows
        else tuple(np.zeros(0, dtype=np.int64) for _ in design_dims)
    )
    at = (*where, cond, real)
    types = {f.name: f.type for f in table.schema}
    import pyarrow as pa

    data_vars: dict[str, Any] = {}
    for name in table.column_names:
        if name in axes or name in spec.condition_keys or name in KEY_COLUMNS:
            continue
        t = types[name]
        if pa.types.is_floating(t):
            arr = np.full(full, np.nan)
            arr[at] = np.array([np.nan if v is None else v for v in cols[name]], dtype=float)
        elif pa.types.is_integer(t):
            arr = np.full(full, -1, dtype=np.int64)
            arr[at] = np.array([-1 if v is None else v for v in cols[name]], dtype=np.int64)
        else:
            arr = np.full(full, "", dtype=object)
            arr[at] = np.array(["" if v is None else str(v) for v in cols[name]], dtype=object)
        data_vars[name] = (dims, arr)
    d = designs_of(table, spec)
    agg_index = {tuple(d.values[a][i] for a in axes): i for i in range(d.n)}
    for m in METRICS:
        arr = np.full(shape, np.nan)
        for k in keys:
            i = agg_index.get(k)
            if i is not None:
                arr[index_of[k]] = d.metrics[m][i]
        data_vars[f"aggregate.{m}"] = (
            tuple(design_dims),
            arr,
            {"aggregate": d.aggregate, "over": "the conditions (weights: weight)"},
        )
    coords: dict[str, Any] = {}
    if grid:
        for a, vals in zip(axes, axis_values):
            coords[a] = (
                a,
                np.array(vals, dtype=float if spec.axes[axes.index(a)].numeric else object),
            )
    else:
        coords["design"] = ("design", np.arange(len(keys), dtype=np.int64))
        for j, a in enumerate(spec.axes):
            coords[a.key] = (
                "design",
                np.array([k[j] for k in keys], dtype=float if a.numeric else object),
            )
        first = {}
        for i, k in enumerate(row_keys):
            first.setdefault(k, i)
        for c in extra:
            vals = [cols[c][first[k]] for k in keys]
            if c == "trial_state":
                coords[c] = (
                    "design",
                    np.array(["" if v is None else v for v in vals], dtype=object),
                )
            elif c == "trial_feasible":
                coords[c] = ("design", np.array([bool(v) for v in vals], dtype=bool))
            else:
                coords[c] = (
                    "design",
                    np.array([-1 if v is None else v for v in vals], dtype=np.int64),
                )
    coords["condition"] = ("condition", np.arange(n_cond, dtype=np.int64))
    coords["road"] = ("condition", np.array([c.road for c in spec.conditions], dtype=object))
    coords["speed_m_s"] = (
        "condition",
        np.array(
            [np.nan if c.speed_m_s is None else c.speed_m_s for c in spec.conditions], dtype=float
        ),
    )
    coords["weight"] = ("condition", np.array([c.weight for c in spec.conditions], dtype=float))
    coords["condition_label"] = (
        "condition",
        np.array([c.label(spec.condition_keys) for c in spec.conditions], dtype=object),
    )
    coords["realisation"] = ("realisation", np.arange(n_real, dtype=np.int64))
    coords["road_seed"] = (
        "realisation",
        np.array([spec.base.road_seed + r for r in range(n_real)], dtype=np.int64),
    )
    attrs = {
        "ride_sim.sweep": meta.get("ride_sim.sweep", ""),
        "ride_sim.sweep_digest": meta.get("ride_sim.sweep_digest", ""),
        "ride_sim.version": meta.get("ride_sim.version", ""),
        "sweep_name": spec.name,
        "aggregate": d.aggregate,
        "design_layout": "grid" if grid else "design",
    }
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def netcdf_engine() -> str:
    """The xarray engine of the first installed netCDF writer (:data:`ENGINES`)."""
    for engine, module in ENGINES:
        if importlib.util.find_spec(module) is not None:
            return engine
    raise ConfigError(
        "no netCDF writer installed (pip install netCDF4, h5netcdf or scipy)", key="--out"
    )


def write_netcdf(ds: Any, out: Path, engine: str | None = None) -> str:
    """``ds`` to ``out`` (written under a temporary name, then renamed); returns the engine used.

    Raises:
        ConfigError: the data cannot be stored by that format (a 64-bit integer in netCDF-3).
    """
    engine = engine or netcdf_engine()
    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        ds.to_netcdf(tmp, engine=engine)
        os.replace(tmp, out)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ConfigError(
            f"cannot write netCDF with {engine} ({one_line(exc)[:200]}; netCDF4 or h5netcdf "
            "write 64-bit integers)",
            key="--out",
        ) from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return engine
