"""The sweep's final merge of 1,000,000 synthetic cases: the driver's peak memory and time.

A sweep file of 4 seat designs x 2 conditions x 125,000 road realisations of quarter_car
(1,000,000 cases), its parts written as a run writes them (64 cases a part, random metric
values: 15,625 part files), then ``ResultStore.finalise`` alone in a fresh process: its peak
resident memory (``ru_maxrss``, the imports included), that before the merge, and the wall
time. The merged file is checked: one row per case, in case order, equal to the parts' rows.
The estimate ``sweep run`` prints for that file (``ride_sim.sweep.runner.estimate_run``) is
given beside the measurement.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SWEEP = """\
name: merge_bench
base: {{model: quarter_car, road: iso8608_C, controller: passive, duration_s: 10.0, rate_hz: 1000}}
conditions: {{road: [C, D], realisations: {realisations}}}
axes:
  links.seat.stiffness_n_m: [20000, 40000, 80000, 160000]
"""
CELLS = 8  # designs x conditions


def write_parts(spec, store, per_part: int = 64, seed: int = 0) -> int:
    """Parts of every case of ``spec`` with random metric values, as a run writes them."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ride_sim.sweep.results import identity_columns

    rng = np.random.default_rng(seed)
    identity = set(identity_columns(spec))
    store.parts.mkdir(parents=True, exist_ok=True)
    meta = {b"ride_sim.sweep_digest": spec.digest.encode()}
    n = 0
    chunk: list = []

    def flush() -> None:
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
        table = pa.Table.from_arrays(cols, schema=store.schema).replace_schema_metadata(meta)
        pq.write_table(table, store.parts / f"part-{chunk[0].case_id:012d}-synthetic.parquet")

    for case in spec.iter_cases():
        chunk.append(case)
        n += 1
        if len(chunk) == per_part:
            flush()
            chunk = []
    if chunk:
        flush()
    return n


def _child(sweep: Path, out: Path) -> dict:
    import resource

    from ride_sim.sweep import load_sweep
    from ride_sim.sweep.results import ResultStore

    spec = load_sweep(sweep, check=False)
    store = ResultStore(out, spec)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    rows = store.finalise()
    wall = time.perf_counter() - t0
    return {
        "rows": rows,
        "wall_s": wall,
        "rss_before": before,
        "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }


def run_all(cases: int) -> dict:
    import numpy as np
    import pyarrow.parquet as pq

    from ride_sim.sweep import load_sweep
    from ride_sim.sweep.results import ResultStore
    from ride_sim.sweep.runner import estimate_run

    work = Path(tempfile.mkdtemp(prefix="bench_sweep_merge_"))
    try:
        sweep = work / "sweep.yaml"
        sweep.write_text(SWEEP.format(realisations=max(1, cases // CELLS)))
        spec = load_sweep(sweep, check=False)
        out = work / "r.parquet"
        store = ResultStore(out, spec)
        t0 = time.perf_counter()
        n = write_parts(spec, store)
        write_s = time.perf_counter() - t0
        parts_bytes = sum(p.stat().st_size for p in store.part_files())
        first = pq.read_table(store.part_files()[0])
        proc = subprocess.run(
            [sys.executable, "-m", "bench.sweep_merge", "--child", str(sweep), str(out)],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=7200,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        f = pq.ParquetFile(out)
        ids = pq.read_table(out, columns=["case_id"]).column(0).to_numpy()
        if r["rows"] != n or f.metadata.num_rows != n or not np.array_equal(ids, np.arange(n)):
            raise RuntimeError(f"merged {r['rows']} rows of {n}, or not in case order")
        head = pq.read_table(out).slice(0, first.num_rows).to_pylist()
        if head != first.to_pylist():
            raise RuntimeError("the merged rows differ from the parts'")
        est = estimate_run(spec, store.schema, 0, 0, 64, None)
        return {
            "cases": n,
            "write_s": write_s,
            "parts_bytes": parts_bytes,
            "result_bytes": out.stat().st_size,
            "row_groups": f.metadata.num_row_groups,
            **r,
            "estimate_memory": est.memory_bytes,
            "estimate_result": est.result_bytes,
        }
    finally:
        import shutil

        shutil.rmtree(work, ignore_errors=True)


def figures(r: dict) -> list:
    from .common import Figure

    mb = 1e6
    sec = "8 sweep"
    return [
        Figure(
            sec,
            f"final merge of {r['cases']:,} synthetic cases: driver peak memory",
            f"{r['peak_rss'] / mb:.0f} MB ({r['rss_before'] / mb:.0f} MB before the merge: imports)",
            f"estimate printed by `sweep run` for this file: {r['estimate_memory'] / mb:.0f} MB",
            "<= 500 MB",
            r["peak_rss"] <= 500 * mb,
            "",
            f"merge {r['wall_s']:.0f} s; {r['parts_bytes'] / mb:.0f} MB of parts into a {r['result_bytes'] / mb:.0f}"
            f" MB result of {r['row_groups']} row groups (estimate {r['estimate_result'] / mb:.0f} MB)",
        ),
    ]


def _main() -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=1_000_000)
    p.add_argument("--child", nargs=2, type=Path, metavar=("SWEEP", "OUT"))
    a = p.parse_args()
    if a.child:
        print(json.dumps(_child(*a.child)))
        return 0
    r = run_all(a.cases)
    print(json.dumps(r, indent=1))
    for f in figures(r):
        print(f"{f.name}: {f.measured} | {f.reference} | {f.target} {f.status} | {f.note}")
    return 0


if __name__ == "__main__":
    sys.exit(_main())
