"""ride_sim.sweep.results: the streaming merge of a sweep's parts (memory against the row count)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ride_sim.sweep import load_sweep
from ride_sim.sweep.results import ResultStore, identity_columns

ROOT = Path(__file__).resolve().parents[3]

SWEEP = """\
name: synthetic
base: {{model: quarter_car, road: iso8608_C, controller: passive, duration_s: 2.0, rate_hz: 500, settle_s: 0.5}}
conditions: {{road: [C, D], realisations: {realisations}}}
axes:
  links.seat.stiffness_n_m: [20000, 40000, 80000, 160000]
"""

#: Run in a fresh process: the merge alone, its peak of Arrow memory (the pool's high-water mark)
#: and of Python allocations (tracemalloc: lists, numpy arrays).
CHILD = textwrap.dedent("""\
    import json, sys, tracemalloc
    import pyarrow as pa
    from ride_sim.sweep import load_sweep
    from ride_sim.sweep.results import ResultStore
    store = ResultStore(sys.argv[2], load_sweep(sys.argv[1], check=False))
    base = pa.default_memory_pool().max_memory()
    tracemalloc.start()
    rows = store.finalise(rows_per_group=int(sys.argv[3]))
    print(json.dumps({"rows": rows, "arrow": pa.default_memory_pool().max_memory() - base,
                      "python": tracemalloc.get_traced_memory()[1]}))
    """)


def synthetic_parts(spec, store: ResultStore, per_part: int = 64, seed: int = 0) -> int:
    """Parts of every case of ``spec`` with random metric values (as a run writes them)."""
    rng = np.random.default_rng(seed)
    identity = set(identity_columns(spec))
    store.parts.mkdir(parents=True, exist_ok=True)
    cases = list(spec.iter_cases())
    for start in range(0, len(cases), per_part):
        chunk = cases[start : start + per_part]
        cols = []
        for f in store.schema:
            if f.name in identity:
                cols.append(
                    pa.array(
                        [
                            c.key
                            if f.name == "case_key"
                            else c.case_id
                            if f.name == "case_id"
                            else c.scenario.road_seed
                            if f.name == "road_seed"
                            else c.values.get(f.name)
                            for c in chunk
                        ],
                        f.type,
                    )
                )
            elif f.name == "status":
                cols.append(pa.array(["ok"] * len(chunk), f.type))
            elif pa.types.is_floating(f.type):
                cols.append(pa.array(rng.random(len(chunk)), f.type))
            else:
                cols.append(pa.nulls(len(chunk), f.type))
        table = pa.Table.from_arrays(cols, schema=store.schema).replace_schema_metadata(
            {b"ride_sim.sweep_digest": spec.digest.encode()}
        )
        pq.write_table(table, store.parts / f"part-{chunk[0].case_id:012d}-synthetic.parquet")
    return len(cases)


def merge_in_child(tmp_path: Path, realisations: int, rows_per_group: int) -> tuple[dict, int]:
    folder = tmp_path / f"r{realisations}"
    folder.mkdir()
    path = folder / "sweep.yaml"
    path.write_text(SWEEP.format(realisations=realisations))
    spec = load_sweep(path, check=False)
    out = folder / "r.parquet"
    n = synthetic_parts(spec, ResultStore(out, spec))
    expected = pa.concat_tables(
        pq.read_table(p) for p in sorted(ResultStore(out, spec).part_files())
    )
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), str(out), str(rows_per_group)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    merged = pq.read_table(out)
    assert got["rows"] == n == merged.num_rows and merged.column("case_id").to_pylist() == list(
        range(n)
    )
    assert (
        merged.slice(0, 50).to_pylist() == expected.slice(0, 50).to_pylist()
    )  # the rows, in case order
    assert pq.ParquetFile(out).metadata.num_row_groups == -(-n // rows_per_group)
    return got, merged.nbytes


def test_the_merge_streams_its_memory_grows_far_less_than_the_rows(tmp_path):
    small, small_bytes = merge_in_child(tmp_path, 250, 512)  # 2,000 cases
    large, large_bytes = merge_in_child(tmp_path, 2000, 512)  # 16,000 cases
    grew = (large["arrow"] + large["python"]) - (small["arrow"] + small["python"])
    # holding the rows would grow by at least their bytes (14,000 rows more); streaming holds keys
    # and a few row groups
    assert large_bytes - small_bytes > 2_000_000
    assert grew < 0.25 * (large_bytes - small_bytes), (small, large, small_bytes, large_bytes)
    assert large["arrow"] < 0.5 * large_bytes, (large, large_bytes)
