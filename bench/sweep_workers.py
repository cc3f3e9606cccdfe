"""Sweep on user-started Dask workers against the sweep's own LocalCluster: CPU per case.

`dask worker` runs each worker under a nanny that sets ``MALLOC_TRIM_THRESHOLD_=65536``, which
turns glibc's dynamic mmap threshold off; the sweep's client registers
``ride_sim.sweep.cluster.tune_allocator`` on every worker to undo that. Measured in one run, each
configuration in fresh processes, on the bench's sweep (``bench.sweep.SWEEP``):

- ``local``: ``run_sweep`` on its LocalCluster of 2 workers;
- ``user``: a ``dask scheduler`` and two ``dask worker --nthreads 1`` started as a user does, and
  ``run_sweep(scheduler=...)``;
- ``user, not tuned``: the same with the client's ``register_allocator`` replaced by a no-op (the
  workers keep the nanny's thresholds: the reference of what the fix removes).

CPU per case is the cases' own thread CPU in the workers (the result's ``road_s + loop_s +
metrics_s``, the same measurement in every configuration), and, for the whole configuration, the
CPU of the driver, scheduler, nannies and workers divided by the cases.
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


def _tree_cpu_s(pids: list[int]) -> float:
    import psutil

    total = 0.0
    for pid in pids:
        try:
            p = psutil.Process(pid)
            for q in [p, *p.children(recursive=True)]:
                t = q.cpu_times()
                total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def _child(mode: str, sweep: Path, out: Path, scheduler: str | None) -> dict:
    """One run in this fresh process (``python -m bench.sweep_workers --child MODE``)."""
    import resource

    from ride_sim.sweep import cluster, load_sweep
    from ride_sim.sweep.runner import run_sweep

    if mode == "untuned":
        cluster.register_allocator = lambda client: (
            None
        )  # the reference: the nanny's thresholds kept
    spec = load_sweep(sweep)
    summary = run_sweep(
        spec,
        out,
        scheduler=scheduler,
        n_workers=None if scheduler else 2,
        overwrite=True,
        stream=None,
    )
    cpu = sum(
        getattr(resource.getrusage(who), f)
        for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        for f in ("ru_utime", "ru_stime")
    )
    return {
        "computed": summary.computed,
        "lost": summary.lost,
        "cpu_s": cpu,
        "wall_s": summary.wall_s - summary.startup_s,
    }


def _start_user_cluster(work: Path, env: dict) -> tuple[list[subprocess.Popen], str]:
    """``dask scheduler`` and two ``dask worker --nthreads 1`` on 127.0.0.1, as a user starts them."""
    dask = str(Path(sys.executable).with_name("dask"))
    file = work / f"scheduler-{time.monotonic_ns()}.json"
    procs = [
        subprocess.Popen(
            [
                dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(file),
            ],
            env=env,
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    deadline = time.monotonic() + 60
    while not file.exists() or not file.read_text().strip():
        if time.monotonic() > deadline:
            raise RuntimeError("dask scheduler did not start")
        time.sleep(0.2)
    address = json.loads(file.read_text())["address"]
    for _ in range(2):
        procs.append(
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                env=env,
                cwd=REPO,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=120)
    return procs, address


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()


def run_all(cases: int, duration_s: float, repeats: int = 2) -> dict:
    """Each configuration ``repeats`` times, in mirrored order (local, user, untuned, ...)."""
    import pyarrow.parquet as pq

    from .sweep import DESIGNS, SWEEP, _env

    work = Path(tempfile.mkdtemp(prefix="bench_sweep_workers_"))
    sweep = work / "sweep.yaml"
    sweep.write_text(SWEEP.format(duration=duration_s, realisations=max(1, cases // DESIGNS)))
    env = {**_env(), "PYTHONPATH": str(REPO)}
    order = ["local", "user", "untuned"]
    order = order + order[::-1] if repeats == 2 else order * repeats
    runs: dict[str, list[dict]] = {}
    for mode in order:
        out = work / f"{mode}.parquet"
        procs, address = ([], None) if mode == "local" else _start_user_cluster(work, env)
        try:
            cpu0 = _tree_cpu_s([p.pid for p in procs])
            cmd = [
                sys.executable,
                "-m",
                "bench.sweep_workers",
                "--child",
                mode,
                "--sweep",
                str(sweep),
                "--result",
                str(out),
            ] + (["--scheduler", address] if address else [])
            proc = subprocess.run(
                cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=3600
            )
            cluster_cpu = _tree_cpu_s([p.pid for p in procs]) - cpu0
        finally:
            _stop(procs)
        if proc.returncode != 0:
            raise RuntimeError(f"{mode}: {proc.stderr[-2000:]}")
        one = json.loads(proc.stdout.strip().splitlines()[-1])
        if one["lost"] or one["computed"] == 0:
            raise RuntimeError(f"{mode}: {one}")
        t = pq.read_table(out, columns=["road_s", "loop_s", "metrics_s", "status"])
        one["case_cpu_ms"] = (
            1e3
            * sum(sum(t.column(c).to_pylist()) for c in ("road_s", "loop_s", "metrics_s"))
            / t.num_rows
        )
        one["total_cpu_ms"] = 1e3 * (one["cpu_s"] + cluster_cpu) / one["computed"]
        runs.setdefault(mode, []).append(one)
    mean = {
        m: {
            k: sum(e[k] for e in each) / len(each)
            for k in ("case_cpu_ms", "total_cpu_ms", "wall_s")
        }
        for m, each in runs.items()
    }
    for m, each in runs.items():
        mean[m]["each"] = [round(e["case_cpu_ms"], 2) for e in each]
    return {"cases": runs["local"][0]["computed"], "mean": mean}


def figures(r: dict) -> list:
    from .common import Figure

    m = r["mean"]
    ratio = m["user"]["case_cpu_ms"] / m["local"]["case_cpu_ms"]
    before = m["untuned"]["case_cpu_ms"] / m["local"]["case_cpu_ms"]
    sec = "8 sweep"
    return [
        Figure(
            sec,
            f"CPU per case on 2 user-started `dask worker` processes / on the LocalCluster ({r['cases']:,} "
            "cases each)",
            f"{ratio:.2f}x ({m['user']['case_cpu_ms']:.2f} against {m['local']['case_cpu_ms']:.2f} ms)",
            f"user workers with the nanny's thresholds kept: {m['untuned']['case_cpu_ms']:.2f} ms ({before:.2f}x)",
            "<= 1.2x",
            ratio <= 1.2,
            "",
            f"each run (ms, in order): local {m['local']['each']}, user {m['user']['each']}, not tuned "
            f"{m['untuned']['each']}; whole configuration (driver, scheduler, nannies, workers) "
            f"{m['local']['total_cpu_ms']:.2f} / {m['user']['total_cpu_ms']:.2f} / "
            f"{m['untuned']['total_cpu_ms']:.2f} ms a case",
        ),
    ]


def _main() -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=2000)
    p.add_argument("--child", choices=("local", "user", "untuned"))
    p.add_argument("--sweep", type=Path)
    p.add_argument("--result", type=Path)
    p.add_argument("--scheduler")
    a = p.parse_args()
    if a.child:
        print(json.dumps(_child(a.child, a.sweep, a.result, a.scheduler)))
        return 0
    r = run_all(a.cases, 10.0)
    print(json.dumps(r, indent=1))
    for f in figures(r):
        print(f"{f.name}: {f.measured} | {f.reference} | {f.target} {f.status} | {f.note}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONPATH", str(REPO))
    sys.exit(_main())
