"""The sweep's result: one Parquet file, one row per case, written incrementally and keyed by case.

While a sweep runs, every finished chunk of cases is one small Parquet file in
``RESULT.parquet.parts/`` (written under a temporary name, then renamed: a part is whole or
absent, whatever kills the run). At the end the parts and any earlier ``RESULT.parquet`` are
merged into ``RESULT.parquet`` (rows sorted by ``case_id``, one per case; written under a
temporary name and renamed) and the parts folder is removed. An interrupted sweep leaves its
parts; ``--resume`` reads which cases they and the result hold and computes only the others.

The file's key-value metadata: ``ride_sim.sweep`` (the sweep file's text), ``ride_sim.sweep_source``
(its path), ``ride_sim.sweep_digest`` (:attr:`SweepSpec.digest`; a resume refuses a result of
another sweep), ``ride_sim.version``, ``ride_sim.machine`` (JSON: host, platform, CPUs, Python
and library versions) and ``ride_sim.run`` (JSON: how the last run was executed).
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

    fields: list[Any] = [pa.field("case_id", pa.int64(), nullable=False)]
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
        meta = {"ride_sim.sweep": self.spec.text, "ride_sim.sweep_source": self.spec.source,
                "ride_sim.sweep_digest": self.spec.digest, "ride_sim.version": __version__,
                "ride_sim.machine": json.dumps(machine_info(), sort_keys=True),
                "ride_sim.run": json.dumps(self.run_info, sort_keys=True, default=str)}
        return {k.encode(): v.encode() for k, v in meta.items()}

    def _check_digest(self, path: Path) -> None:
        digest = read_metadata(path).get("ride_sim.sweep_digest")
        if digest != self.spec.digest:
            raise ConfigError(f"'{path}' holds the results of another sweep (digest {str(digest)[:12]}, this file "
                              f"{self.spec.digest[:12]}): give another --out or --overwrite", key="--resume")

    # -- state -------------------------------------------------------------------------------------
    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet")) if self.parts.is_dir() else []

    def has_state(self) -> bool:
        return self.out.exists() or bool(self.part_files())

    def _check_columns(self, path: Path) -> None:
        """Every column of this sweep's schema, of its type (a file of the same sweep written by another
        version of ride_sim, or edited, may lack some: the merge could not cast it)."""
        import pyarrow.parquet as pq

        schema = pq.read_schema(path)
        for f in self.schema:
            i = schema.get_field_index(f.name)
            if i < 0:
                raise ConfigError(f"'{path}' has no column '{f.name}' (written by another version of ride_sim, or "
                                  "edited): --overwrite to start again, or another --out", key="--resume")
            if schema.field(i).type != f.type:
                raise ConfigError(f"'{path}': column '{f.name}' is {schema.field(i).type}, not {f.type}: "
                                  "--overwrite to start again, or another --out", key="--resume")

    def done_case_ids(self) -> set[int]:
        """Cases already in the result or its parts. Each file is checked to be of this sweep (its
        digest), to have its columns, and to hold only its case ids 0 .. n-1 (a file whose rows
        belong to no case of the sweep is not completed: ConfigError, nothing written)."""
        import pyarrow.parquet as pq

        n = self.spec.n_cases
        done: set[int] = set()
        for path in ([self.out] if self.out.exists() else []) + self.part_files():
            self._check_digest(path)
            self._check_columns(path)
            ids = [int(i) for i in pq.read_table(path, columns=["case_id"]).column(0).to_pylist() if i is not None]
            foreign = sorted({i for i in ids if not 0 <= i < n})
            if foreign:
                shown = ", ".join(f"{i:,}" for i in foreign[:3]) + (", ..." if len(foreign) > 3 else "")
                raise ConfigError(f"'{path}' holds {len(foreign):,} case id(s) this sweep does not have ({shown}; "
                                  f"its cases are 0..{n - 1:,}): --overwrite to start again, or another --out",
                                  key="--resume")
            done.update(ids)
        return done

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

    def finalise(self, *, keep_old: bool = True) -> int:
        """Merge the old result (``keep_old``) and the parts into ``out``; returns the row count."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = []
        if keep_old and self.out.exists():
            self._check_digest(self.out)
            tables.append(pq.read_table(self.out).cast(self.schema))
        for path in self.part_files():
            tables.append(pq.read_table(path).cast(self.schema))
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        ids = np.asarray(table.column("case_id").to_numpy())
        _, first = np.unique(ids, return_index=True)  # one row per case (sorted by case_id)
        table = table.take(pa.array(first)).replace_schema_metadata(self.metadata())
        tmp = self.out.with_name("." + self.out.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out)
        self.clear()
        return table.num_rows


def read_result(path: str | os.PathLike, columns: Iterable[str] | None = None):
    """A result file as a pyarrow Table."""
    import pyarrow.parquet as pq

    return pq.read_table(path, columns=list(columns) if columns is not None else None)
