"""Sweep: a quarter-car sweep (10 s at 1 kHz, class C) serially in-process and on a LocalCluster.

The sweep: 100 seat designs (stiffness x damping, 10 x 10) of quarter_car with pid_seed on
iso8608_C, each on ``cases / 100`` road realisations (issue 14: 10,000 cases). The same sweep,
each in a fresh Python process with single-threaded BLAS:

- serial: ``ride-sim sweep run --serial`` (no Dask: every chunk in the process);
- LocalCluster with 1 and with 2 workers (one thread each).

Wall time counts from the first task to the result file merged (``RunSummary.wall_s`` less the
cluster's start-up, which is reported apart). Also measured: the scheduler's cost per task
(no-op tasks on a 2-worker LocalCluster), the result's bytes per case, and the CPU split of a
case (road generation, closed loop, metrics) from the result's own columns. Correctness: the three
results are equal row for row (except the timing columns). Each configuration runs twice, in the
order serial, 1, 2, 2, 1, serial, and the figures are the means (the host's speed drifts).

In the same section: CPU per case on two user-started ``dask worker`` processes against the
LocalCluster (:mod:`bench.sweep_workers`), and the final merge of 1,000,000 synthetic cases: the
driver's peak memory (:mod:`bench.sweep_merge`).

Run it alone: ``python -m bench.sweep --cases 1000`` (prints the figures as Markdown), or as a
section of ``bench/run.py`` through :func:`run`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DESIGNS = 100

SWEEP = """name: bench_sweep
description: 100 seat designs of quarter_car + pid_seed on iso8608_C, 10 s at 1 kHz
base: {{model: quarter_car, road: iso8608_C, controller: pid_seed, duration_s: {duration}, rate_hz: 1000}}
realisations: {realisations}
axes:
  links.seat.stiffness_n_m: [20000, 30000, 40000, 50000, 60000, 70000, 80000, 90000, 100000, 110000]
  links.seat.damping_n_s_m: [500, 800, 1100, 1400, 1700, 2000, 2300, 2600, 2900, 3200]
"""


def _env() -> dict[str, str]:
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def _child(mode: str, sweep: Path, out: Path, workers: int) -> dict:
    """One run in this (fresh) process; timing and counts as a dict."""
    from ride_sim.sweep import load_sweep
    from ride_sim.sweep.runner import default_chunk_size, run_sweep

    spec = load_sweep(sweep)
    chunk = default_chunk_size(spec)  # what `ride-sim sweep run` does without --chunk-size
    import resource

    t0 = time.perf_counter()
    summary = run_sweep(spec, out, serial=mode == "serial", n_workers=None if mode == "serial" else workers,
                        chunk_size=chunk, overwrite=True, stream=None)
    total = time.perf_counter() - t0
    # CPU of this process and its finished children (the LocalCluster's nanny and worker
    # processes): what the configuration cost, however busy the host was
    cpu = sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
              for f in ("ru_utime", "ru_stime"))
    return {"mode": mode, "cpu_s": cpu, "workers": workers, "total_s": total, "wall_s": summary.wall_s - summary.startup_s,
            "startup_s": summary.startup_s,
            "computed": summary.computed, "chunk": chunk, "lost": summary.lost, "bytes": out.stat().st_size}


def _scheduler_cost(n_tasks: int = 2000) -> float:
    """Seconds of scheduling per task: no-op tasks through a 2-worker LocalCluster, submitted at once."""
    import logging

    from distributed import Client, LocalCluster, wait

    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.gather(client.map(int, range(50), pure=False))  # warm up
        t0 = time.perf_counter()
        futures = client.map(int, range(n_tasks), pure=False)
        wait(futures)
        return (time.perf_counter() - t0) / n_tasks


def run_all(cases: int, duration_s: float = 10.0, repeats: int = 2) -> dict:
    """Every figure of the module docstring (each configuration in a child process)."""
    import pyarrow.parquet as pq

    work = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    sweep = work / "sweep.yaml"
    sweep.write_text(SWEEP.format(duration=duration_s, realisations=max(1, cases // DESIGNS)))
    from .common import Probe

    # Each configuration twice, in the order serial, 1, 2, 2, 1, serial: the host's speed drifts
    # by 10 % or more from one minute to the next here, and the mirrored order cancels a linear
    # drift from the ratios, which are taken of the mean times.
    order = [("serial", 1), ("dask", 1), ("dask", 2)]
    order = order + order[::-1] if repeats == 2 else order * repeats
    done: dict[str, list[dict]] = {}
    for mode, workers in order:
        key = f"{mode}_{workers}"
        out = work / f"{key}.parquet"
        cmd = [sys.executable, "-m", "bench.sweep", "--child", mode, "--workers", str(workers),
               "--sweep", str(sweep), "--result", str(out)]
        with Probe() as probe:
            proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=REPO, timeout=7200)
        if proc.returncode != 0:
            raise RuntimeError(f"{mode} {workers}: {proc.stderr[-2000:]}")
        one = json.loads(proc.stdout.strip().splitlines()[-1])
        one["load"], one["foreign_cores"] = probe.describe(), probe.foreign_cores
        done.setdefault(key, []).append(one)
    runs = {}
    for key, each in done.items():
        runs[key] = {**each[-1], "walls": [e["wall_s"] for e in each],
                     "load": "; ".join(e["load"] for e in each),
                     "foreign_cores": max(e["foreign_cores"] for e in each)}
        for f in ("wall_s", "cpu_s", "startup_s", "total_s"):
            runs[key][f] = sum(e[f] for e in each) / len(each)
    tables = {k: pq.read_table(work / f"{k}.parquet") for k in runs}
    timing = ["road_s", "loop_s", "metrics_s"]
    ref = tables["serial_1"].drop_columns(timing).to_pylist()
    equal = all(t.drop_columns(timing).to_pylist() == ref for t in tables.values())
    t = tables["dask_2"]
    cpu = {c: sum(t.column(c).to_pylist()) for c in timing}
    statuses = sorted(set(t.column("status").to_pylist()))
    return {"cases": runs["serial_1"]["computed"], "runs": runs, "equal": equal, "cpu_s": cpu,
            "statuses": statuses, "scheduler_s_per_task": _scheduler_cost(),
            "bytes_per_case": runs["dask_2"]["bytes"] / runs["dask_2"]["computed"], "work": str(work)}


def _times(run: dict) -> str:
    return ", ".join(f"{w:.1f}" for w in run["walls"])


def markdown(r: dict) -> str:
    runs = r["runs"]
    n = r["cases"]
    rate = {k: v["computed"] / v["wall_s"] for k, v in runs.items()}
    serial, one, two = runs["serial_1"]["wall_s"], runs["dask_1"]["wall_s"], runs["dask_2"]["wall_s"]
    cpu = r["cpu_s"]
    total_cpu = sum(cpu.values())
    per_worker = rate["dask_1"]
    tasks_1m = 1_000_000 / runs['dask_2']['chunk']
    est_1m = 1_000_000 / (per_worker * 100) + tasks_1m * r["scheduler_s_per_task"]
    cpu_case = {k: 1e3 * v["cpu_s"] / v["computed"] for k, v in runs.items()}
    lines = [
        "| figure | measured | target |",
        "|---|---|---|",
        f"| {n:,} cases, serial in-process | {serial:.1f} s ({rate['serial_1']:.1f} cases/s) | |",
        f"| {n:,} cases, LocalCluster 1 worker | {one:.1f} s ({rate['dask_1']:.1f} cases/s); before the first "
        f"task {runs['dask_1']['startup_s']:.1f} s (cluster start) | |",
        f"| {n:,} cases, LocalCluster 2 workers | {two:.1f} s ({rate['dask_2']:.1f} cases/s); before the first "
        f"task {runs['dask_2']['startup_s']:.1f} s | 10,000 in <= 60 s: {'met' if 10_000 / rate['dask_2'] <= 60 else '**not met**'} "
        f"({10_000 / rate['dask_2']:.0f} s at this rate) |",
        f"| each run's time (s), in the order run | serial {_times(runs['serial_1'])}; 1 worker "
        f"{_times(runs['dask_1'])}; 2 workers {_times(runs['dask_2'])} (the figures above are means) | |",
        f"| cases per task (the default chunking) | {runs['dask_2']['chunk']} ({math.ceil(n / runs['dask_2']['chunk'])} tasks) | |",
        f"| 2 workers / 1 worker | {one / two:.2f}x | >= 1.8x: {'met' if one / two >= 1.8 else '**not met**'} |",
        f"| Dask overhead per core (1 worker vs serial, wall) | {100 * (one / serial - 1):+.1f} % | <= 15 %: "
        f"{'met' if one / serial - 1 <= 0.15 else '**not met**'} |",
        f"| CPU per case, whole process and its workers (start-up included) | serial {cpu_case['serial_1']:.1f} ms, "
        f"1 worker {cpu_case['dask_1']:.1f} ms, 2 workers {cpu_case['dask_2']:.1f} ms: Dask "
        f"{100 * (cpu_case['dask_1'] / cpu_case['serial_1'] - 1):+.1f} % | |",
        f"| CPU of a case (thread CPU time in the workers) | road {1e3 * cpu['road_s'] / n:.1f} ms ({100 * cpu['road_s'] / total_cpu:.0f} %), loop "
        f"{1e3 * cpu['loop_s'] / n:.1f} ms ({100 * cpu['loop_s'] / total_cpu:.0f} %), metrics "
        f"{1e3 * cpu['metrics_s'] / n:.1f} ms ({100 * cpu['metrics_s'] / total_cpu:.0f} %) | road <= 20 %: "
        f"{'met' if cpu['road_s'] / total_cpu <= 0.2 else '**not met**'} |",
        f"| scheduler cost per task (no-op tasks, 2 workers) | {1e3 * r['scheduler_s_per_task']:.2f} ms | |",
        f"| result bytes per case (Parquet) | {r['bytes_per_case']:.0f} B | |",
        f"| 1,000,000 cases on 100 workers (estimate) | {est_1m / 60:.1f} min: 1e6 / (100 x "
        f"{per_worker:.1f} cases/s) + {tasks_1m:,.0f} tasks x {1e3 * r['scheduler_s_per_task']:.2f} ms of "
        f"scheduling (serial in the scheduler); result {1e6 * r['bytes_per_case'] / 2**20:.0f} MiB | |",
        "",
        f"The three results are {'equal row for row' if r['equal'] else '**not equal**'} (timing columns aside); "
        f"statuses {', '.join(r['statuses'])}.",
    ]
    return "\n".join(lines)


def figures(r: dict) -> list:
    """The section's figures for bench/run.py (targets of issue 14, item 6 and 7)."""
    from .common import Figure

    runs = r["runs"]
    n = r["cases"]
    rate = {k: v["computed"] / v["wall_s"] for k, v in runs.items()}
    serial, one, two = runs["serial_1"]["wall_s"], runs["dask_1"]["wall_s"], runs["dask_2"]["wall_s"]
    cpu = r["cpu_s"]
    total_cpu = sum(cpu.values())
    road_share = cpu["road_s"] / total_cpu
    t10k = 10_000 / rate["dask_2"]
    sec = "8 sweep"
    idle = 10_000 * total_cpu / n / 2
    return [
        Figure(sec, f"{n:,} cases on a LocalCluster of 2 workers (10,000-case time at this rate)",
               f"{two:.1f} s ({rate['dask_2']:.1f} cases/s; {t10k:.0f} s for 10,000)",
               f"serial in-process {serial:.1f} s ({rate['serial_1']:.1f} cases/s)", "10,000 cases <= 60 s",
               t10k <= 60, runs["dask_2"]["load"],
               f"the cases' own CPU ({1e3 * total_cpu / n:.1f} ms a case) gives {idle:.0f} s for 10,000 on two idle cores"),
        Figure(sec, "2 workers / 1 worker", f"{one / two:.2f}x", f"1 worker {one:.1f} s ({rate['dask_1']:.1f} cases/s)",
               ">= 1.8x", one / two >= 1.8, runs["dask_1"]["load"] + "; " + runs["dask_2"]["load"]),
        Figure(sec, "Dask overhead per core (1 worker against serial, wall)", f"{100 * (one / serial - 1):+.1f} %",
               f"serial {serial:.1f} s", "<= 15 %", one / serial - 1 <= 0.15,
               runs["serial_1"]["load"] + "; " + runs["dask_1"]["load"]),
        Figure(sec, "road share of a case's CPU (thread CPU in the workers)", f"{100 * road_share:.0f} %",
               f"road {1e3 * cpu['road_s'] / n:.2f} ms, loop {1e3 * cpu['loop_s'] / n:.2f} ms, metrics "
               f"{1e3 * cpu['metrics_s'] / n:.2f} ms a case", "<= 20 %", road_share <= 0.2, runs["dask_2"]["load"]),
        Figure(sec, "scheduler cost per task (no-op tasks, 2 workers)", f"{1e3 * r['scheduler_s_per_task']:.2f} ms"),
        Figure(sec, "result bytes per case (Parquet)", f"{r['bytes_per_case']:.0f} B"),
    ]


def run(ctx):  # bench/run.py section interface
    quick = getattr(ctx, "quick", False)
    cases = getattr(ctx, "sweep_cases", None) or (200 if quick else 10_000)
    r = run_all(cases, 2.0 if quick else 10.0, repeats=1 if quick else 2)
    if not r["equal"]:
        raise RuntimeError("the serial, 1-worker and 2-worker results differ")
    from . import sweep_merge, sweep_workers

    workers = sweep_workers.run_all(200 if quick else 2000, 2.0 if quick else 10.0, repeats=1 if quick else 2)
    merge = sweep_merge.run_all(20_000 if quick else 1_000_000)
    ctx.artifacts["sweep:text"] = markdown(r)
    return figures(r) + sweep_workers.figures(workers) + sweep_merge.figures(merge)


def _main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=10_000)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--child", choices=("serial", "dask"))
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--sweep", type=Path)
    p.add_argument("--result", type=Path)
    a = p.parse_args()
    if a.child:
        print(json.dumps(_child(a.child, a.sweep, a.result, a.workers)))
        return 0
    r = run_all(a.cases, a.duration)
    print(markdown(r))
    print(json.dumps({k: v for k, v in r.items()}, default=str), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
