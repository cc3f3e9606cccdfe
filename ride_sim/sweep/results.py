"""The sweep's result: one Parquet file, one row per case, written incrementally and keyed by content.

While a sweep runs, every finished chunk of cases is one small Parquet file in
``RESULT.parquet.parts/`` (written under a temporary name, then renamed: a part is whole or
absent, whatever kills the run). At the end the parts and any earlier ``RESULT.parquet`` are
merged into ``RESULT.parquet`` (rows in case order, one per case; written under a temporary name
and renamed) and the parts folder is removed. An interrupted sweep leaves its parts; ``--resume``
reads which cases they and the result hold and computes only the others.

Rows are keyed by ``case_key`` (:func:`ride_sim.sweep.spec.case_key`: the case's scenario and the
code version), not by their number: a resume with a grown sweep file (axis values, conditions or
realisations added) keeps every row whose key is a case of the file and computes the others. The
merge writes each kept row with the file's numbering (``case_id``), design and condition columns
and weights; a row whose key is no case of the file is refused, or dropped when asked.

The merge streams: it reads the keys of every row (one column), then writes the result one row
group of :data:`MERGE_ROWS` cases at a time, reading only the row groups those cases are in, so
the driver holds the keys and a few row groups, never the whole result.

The file's key-value metadata: ``ride_sim.sweep`` (the sweep file's text), ``ride_sim.sweep_source``
(its path), ``ride_sim.sweep_digest`` (:attr:`SweepSpec.digest`), ``ride_sim.version``,
``ride_sim.machine`` (JSON: host, platform, CPUs, Python and library versions) and
``ride_sim.run`` (JSON: how the last run was executed).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import uuid
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ride_sim import __version__
from ride_sim.core.errors import ConfigError
from ride_sim.sweep.spec import SweepSpec

SEGMENT_METRICS = (("peak_m_s2", "float64"), ("a_w_m_s2", "float64"), ("vdv_m_s1_75", "float64"),
                   ("mtvv_m_s2", "float64"), ("comfort", "string"))
SUMMARY_COLUMNS = ("head_a_w_m_s2", "suspension_travel_peak_m", "suspension_travel_rms_m", "tyre_load_ratio_peak",
                   "tyre_load_ratio_rms", "liftoff_s", "actuator_force_peak_n", "actuator_power_peak_w")
TIMING_COLUMNS = ("road_s", "loop_s", "metrics_s")
#: Cases per row group of the merged result (and per step of the streaming merge).
MERGE_ROWS = 16_384
#: Parts kept open (read) at once by the merge: the parts of one row group are consecutive.
_CACHED_GROUPS = 8


@dataclass(frozen=True)
class EncodedPart:
    """One chunk's rows as the bytes of a Parquet part file, with what the run's summary counts.

    Workers return this, not the rows: the Arrow conversion and the Parquet encoding are done
    where the cases ran, in parallel, and the driver only writes bytes (bench/DESIGN_NOTES.md,
    "The sweep's driver shares its core with the workers").
    """

    first_case_id: int
    n_cases: int
    statuses: dict[str, int]
    parquet: bytes


def encode_part(rows: list[dict[str, Any]], schema: Any, digest: str) -> EncodedPart:
    """``rows`` as a Parquet part of ``schema`` (:func:`schema_for`), tagged with the sweep digest."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=schema).replace_schema_metadata(
        {b"ride_sim.sweep_digest": digest.encode()})
    sink = io.BytesIO()
    pq.write_table(table, sink)
    statuses = dict(Counter(r["status"] for r in rows))
    return EncodedPart(min(r["case_id"] for r in rows), len(rows), statuses, sink.getvalue())


def parts_folder(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def schema_for(spec: SweepSpec):
    """The columns of ``spec``'s result: design axes, the conditions' keys (``road``, ``speed_m_s``),
    ``condition`` (its index), ``weight``, ``realisation``, ``road_seed``, ``settle_s``, then per model
    structure the metric columns (the union over the sweep's models), summaries, status."""
    import pyarrow as pa

    from ride_sim.core.model import load_model

    fields: list[Any] = [pa.field("case_id", pa.int64(), nullable=False),
                         pa.field("case_key", pa.string(), nullable=False)]
    for a in spec.axes:
        fields.append(pa.field(a.key, pa.float64() if a.numeric else pa.string()))
    for k in spec.condition_keys:
        fields.append(pa.field(k, pa.float64() if k == "speed_m_s" else pa.string()))
    fields += [pa.field("condition", pa.int64()), pa.field("weight", pa.float64()),
               pa.field("realisation", pa.int64()), pa.field("road_seed", pa.int64()),
               pa.field("settle_s", pa.float64())]
    seen: set[str] = set()
    metric_fields = []

    def add(name: str, kind: str) -> None:
        if name not in seen:
            seen.add(name)
            metric_fields.append(pa.field(name, pa.float64() if kind == "float64" else pa.string()))

    for name in spec.axis_values("model"):
        model = load_model(name)
        for b in model.bodies:
            for m, kind in SEGMENT_METRICS:
                add(f"seg.{b.name}.{m}", kind)
        for lk in model.links:
            if lk.kind in ("suspension", "seat"):
                add(f"link.{lk.name}.travel_peak_m", "float64")
                add(f"link.{lk.name}.travel_rms_m", "float64")
        for lk in model.links:
            if lk.kind == "tyre":
                add(f"tyre.{lk.name}.load_ratio_peak", "float64")
                add(f"tyre.{lk.name}.load_ratio_rms", "float64")
                add(f"tyre.{lk.name}.liftoff_s", "float64")
        for act in model.actuators:
            add(f"actuator.{act.name}.force_peak_n", "float64")
            add(f"actuator.{act.name}.power_peak_w", "float64")
    fields += metric_fields
    fields += [pa.field(c, pa.float64()) for c in SUMMARY_COLUMNS]
    fields += [pa.field("status", pa.string(), nullable=False), pa.field("message", pa.string()),
               pa.field("engine", pa.string()), pa.field("spectral_radius", pa.float64())]
    fields += [pa.field(c, pa.float64()) for c in TIMING_COLUMNS]
    return pa.schema(fields)


def machine_info() -> dict[str, Any]:
    """Where the result was computed (the client's machine; workers may be elsewhere)."""
    import numpy
    import scipy

    info = {"host": platform.node(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "python": sys.version.split()[0], "numpy": numpy.__version__, "scipy": scipy.__version__}
    for name in ("dask", "distributed", "pyarrow"):
        try:
            info[name] = __import__(name).__version__
        except ImportError:
            pass
    return info


def read_metadata(path: Path) -> dict[str, str]:
    """The ``ride_sim.*`` key-value metadata of a result file."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        raise ConfigError(f"'{path}' is not a readable Parquet file ({' '.join(str(exc).split())[:200]})") from None
    return {k.decode(): v.decode() for k, v in meta.items() if k.startswith(b"ride_sim.")}


def identity_columns(spec: SweepSpec) -> list[str]:
    """The columns a row takes from its case in the sweep file (numbering, design, condition), not
    from its computation: a merge rewrites them for the file being run."""
    return [
        "case_id",
        "case_key",
        *spec.axis_keys,
        *spec.condition_keys,
        "condition",
        "weight",
        "realisation",
        "road_seed",
    ]


@dataclass
class Scan:
    """What an existing result and its parts hold, against a sweep file (:meth:`ResultStore.scan`)."""

    done: set[str]  # keys of the file's cases that have a row
    foreign: int = 0  # rows (distinct keys) that are no case of the file
    foreign_example: str = ""  # where the first of them is
    same_sweep: bool = True  # every file was written by this very sweep file (its digest)


class ResultStore:
    """Parts and the merged result of one sweep at ``out`` (see the module docstring)."""

    def __init__(self, out: Path, spec: SweepSpec):
        self.out = Path(out)
        self.parts = parts_folder(self.out)
        self.spec = spec
        self.schema = schema_for(spec)
        self.run_info: dict[str, Any] = {}

    # -- metadata --------------------------------------------------------------------------------
    def metadata(self) -> dict[bytes, bytes]:
        meta = {
            "ride_sim.sweep": self.spec.text,
            "ride_sim.sweep_source": self.spec.source,
            "ride_sim.sweep_digest": self.spec.digest,
            "ride_sim.version": __version__,
            "ride_sim.machine": json.dumps(machine_info(), sort_keys=True),
            "ride_sim.run": json.dumps(self.run_info, sort_keys=True, default=str),
        }
        return {k.encode(): v.encode() for k, v in meta.items()}

    def _same_digest(self, path: Path) -> bool:
        return read_metadata(path).get("ride_sim.sweep_digest") == self.spec.digest

    # -- state -------------------------------------------------------------------------------------
    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet")) if self.parts.is_dir() else []

    def has_state(self) -> bool:
        return self.out.exists() or bool(self.part_files())

    def _sources(self, keep_old: bool = True) -> list[Path]:
        return ([self.out] if keep_old and self.out.exists() else []) + self.part_files()

    def _check_columns(self, path: Path, same_sweep: bool) -> None:
        """The columns of ``path`` against this sweep's schema, or ConfigError on ``--resume``.

        A column must have its type. It may be missing when the merge can fill it: a design or
        condition column (taken from the case), or, in a file of another (smaller) sweep file, a
        metric column of an element its models lack (null). A file of this very sweep file must
        have every column (one that lacks some was written by another version, or edited).
        """
        import pyarrow.parquet as pq

        schema = pq.read_schema(path)
        fillable = set(identity_columns(self.spec)) - {"case_id", "case_key"}
        for f in self.schema:
            i = schema.get_field_index(f.name)
            if i < 0:
                if f.name in fillable or (
                    not same_sweep and f.name.split(".")[0] in ("seg", "link", "tyre", "actuator")
                ):
                    continue
                raise ConfigError(
                    f"'{path}' has no column '{f.name}' (written by another version of ride_sim, or "
                    "edited): --overwrite to start again, or another --out",
                    key="--resume",
                )
            if f.name not in fillable and schema.field(i).type != f.type:
                raise ConfigError(
                    f"'{path}': column '{f.name}' is {schema.field(i).type}, not {f.type}: "
                    "--overwrite to start again, or another --out",
                    key="--resume",
                )

    def scan(self) -> Scan:
        """Which cases of the sweep the result and its parts hold (by :attr:`Case.key`).

        Returns:
            A :class:`Scan`: the keys done, and how many rows are no case of the sweep file (a
            value removed from it, another sweep, another code version). Each file's columns are
            checked first (ConfigError on ``--resume``, nothing written).
        """
        import pyarrow.parquet as pq

        existing: set[str] = set()
        same = True
        sources = self._sources()
        for path in sources:
            this = self._same_digest(path)
            same = same and this
            self._check_columns(path, this)
            existing.update(
                k
                for k in pq.read_table(path, columns=["case_key"]).column(0).to_pylist()
                if k is not None
            )
        done = {k for k in self.spec.iter_keys() if k in existing} if existing else set()
        scan = Scan(done, len(existing) - len(done), same_sweep=same)
        del existing
        for path in sources if scan.foreign else ():
            table = pq.read_table(path, columns=["case_id", "case_key"])
            for cid, key in zip(table.column(0).to_pylist(), table.column(1).to_pylist()):
                if key is not None and key not in done:
                    scan.foreign_example = f"the first: case_id {cid} in '{path}'"
                    return scan
        return scan

    def clear(self) -> None:
        """Forget earlier parts (``--overwrite``); the old result is replaced at :meth:`finalise`."""
        if self.parts.is_dir():
            shutil.rmtree(self.parts)

    # -- writing -----------------------------------------------------------------------------------
    def write_part(self, rows: list[dict[str, Any]]) -> Path:
        """One chunk's rows as a part file (see :meth:`write_encoded`)."""
        return self.write_encoded(encode_part(rows, self.schema, self.spec.digest))

    def write_encoded(self, part: "EncodedPart") -> Path:
        """A part encoded by :func:`encode_part` (in a worker), atomically: temporary name, then rename."""
        self.parts.mkdir(parents=True, exist_ok=True)
        final = self.parts / f"part-{part.first_case_id:012d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = final.with_name("." + final.name + ".tmp")
        tmp.write_bytes(part.parquet)
        os.replace(tmp, final)
        return final

    def finalise(self, *, keep_old: bool = True, rows_per_group: int = MERGE_ROWS) -> int:
        """Merge the old result (``keep_old``) and the parts into ``out``, streaming.

        Args:
            keep_old: keep the rows of the existing result (False: ``--overwrite``).
            rows_per_group: cases per row group written (and per step of the merge).

        Returns:
            The rows written: one per case of the sweep file that has a row in a source (the
            first source holding its key: the old result, then the parts in name order), in case
            order, with the file's design, condition and numbering columns. Rows of no case of
            the file are left out. The parts folder is removed after the rename.
        """
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        files = self._sources(keep_old)
        # every source row's key, file and row group; the index of a key is its first row
        keys, where = [], []
        for s, path in enumerate(files):
            with pq.ParquetFile(path) as f:
                for g in range(f.metadata.num_row_groups):
                    col = f.read_row_group(g, columns=["case_key"]).column(0)
                    keys.extend(col.chunks)
                    n = len(col)
                    where.append(
                        np.column_stack(
                            [
                                np.full(n, s, np.int32),
                                np.full(n, g, np.int32),
                                np.arange(n, dtype=np.int32),
                            ]
                        )
                    )
        all_keys = (
            pa.chunked_array(keys, pa.string()).combine_chunks()
            if keys
            else pa.array([], pa.string())
        )
        located = np.concatenate(where) if where else np.zeros((0, 3), np.int32)
        del keys, where
        identity = identity_columns(self.spec)
        cache: dict[tuple[int, int], Any] = {}
        tmp = self.out.with_name("." + self.out.name + ".tmp")
        written = 0
        with pq.ParquetWriter(tmp, self.schema.with_metadata(self.metadata())) as writer:
            for block in _blocks(self.spec.iter_cases(), rows_per_group):
                block_keys = pa.array([c.key for c in block], pa.string())
                idx = pc.index_in(block_keys, value_set=all_keys).to_numpy(zero_copy_only=False)
                have = (
                    np.flatnonzero(~np.isnan(idx))
                    if idx.dtype.kind == "f"
                    else np.arange(len(block))
                )
                if not len(have):
                    continue
                loc = located[idx[have].astype(np.int64)]
                table = self._take(files, cache, loc)
                cases = [block[i] for i in have]
                columns = []
                for f in self.schema:
                    if f.name in identity:
                        columns.append(
                            pa.array([_identity_value(c, f.name) for c in cases], f.type)
                        )
                    elif f.name in table.column_names:
                        columns.append(table.column(f.name).cast(f.type))
                    else:
                        columns.append(pa.nulls(len(cases), f.type))
                writer.write_table(pa.Table.from_arrays(columns, schema=writer.schema))
                written += len(cases)
        del cache, files
        os.replace(tmp, self.out)
        self.clear()
        return written

    @staticmethod
    def _take(files: list[Path], cache: dict, loc: np.ndarray):
        """The rows at ``loc`` ((file, row group, row) each) in that order; the row groups read are
        kept in ``cache`` (at most _CACHED_GROUPS, the oldest dropped)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        pieces, order = [], []
        groups = loc[:, 0].astype(np.int64) << 32 | loc[:, 1].astype(np.int64)
        for g in dict.fromkeys(groups.tolist()):
            s, rg = g >> 32, g & 0xFFFFFFFF
            if (s, rg) not in cache:
                if len(cache) >= _CACHED_GROUPS:
                    cache.pop(next(iter(cache)))
                with pq.ParquetFile(
                    files[s]
                ) as f:  # opened when read: a sweep has thousands of parts
                    cache[(s, rg)] = f.read_row_group(rg)
            at = np.flatnonzero(groups == g)
            pieces.append(cache[(s, rg)].take(pa.array(loc[at, 2])))
            order.append(at)
        table = (
            pa.concat_tables(pieces, promote_options="permissive") if len(pieces) > 1 else pieces[0]
        )
        return table.take(pa.array(np.argsort(np.concatenate(order), kind="stable")))


def _blocks(items: Iterable[Any], size: int) -> Iterable[list[Any]]:
    block: list[Any] = []
    for item in items:
        block.append(item)
        if len(block) == size:
            yield block
            block = []
    if block:
        yield block


def _identity_value(case: Any, name: str) -> Any:
    if name == "case_id":
        return case.case_id
    if name == "case_key":
        return case.key
    if name == "road_seed":
        return case.scenario.road_seed
    return case.values.get(name)


def read_result(path: str | os.PathLike, columns: Iterable[str] | None = None):
    """A result file as a pyarrow Table."""
    import pyarrow.parquet as pq

    return pq.read_table(path, columns=list(columns) if columns is not None else None)
