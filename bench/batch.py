"""2. Batch: 1,000 ISO 8608 class C realisations x 10 s at 1 kHz through quarter_car (pid_seed).

Each worker generates the road of its realisations with one ``sample_batch`` call of the
shipped iso8608_C road (realisation i is seed 1000 + i), runs them through
``engine.simulate_batch`` (the linear closed loop as one discrete LTI system; it is handed the
generated road, 50 realisations per call) and computes every metric: per body segment (body,
seat, pelvis, torso, viscera, head) the Wk-weighted r.m.s. a_w, VDV, MTVV and crest factor, the
suspension travel (peak and r.m.s. deflection) and the tyre load ratio (peak |dynamic / static|,
minimum). Two worker processes, one per core, forked from a process with single-threaded BLAS
(scipy's filters hold the GIL, and two BLAS threads per process on two cores only fight); the
same pipeline with one worker is the reference. Road generation, loop and metrics are timed
apart inside the workers.
Correctness: a few realisations are run again through the per-step ``engine.simulate`` with the
road built for that realisation's seed; their outputs must equal the batch's to 1e-9 (test
suite's scale rule) and their metrics, from ``segment_report``, the batch's to 1e-9 relative.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from .common import REPO, Figure, check, check_close, fmt_time, load_note, single_blas_env

SEGMENTS = ("body", "seat", "pelvis", "torso", "viscera", "head")
EXTRA = ("suspension.deflection", "tyre.load_ratio")
SEED0 = 1000
RATE = 1000.0
TARGET_S = 5.0
CONTROLLER = "pid_seed"
METRIC_KEYS = ("a_w", "vdv", "mtvv", "crest")
SUB_BATCH = 50  # realisations per simulate_batch call inside a task

_W: dict = {}


def _init(duration_s: float) -> None:
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim.core.model import load_model

    model = load_model("quarter_car")
    _W.update(model=model, road=load_road("iso8608_C"), controller=load_controller(CONTROLLER, model, RATE),
              duration=duration_s,
              outputs=[f"{s}.z.acc" for s in SEGMENTS] + list(EXTRA))
    # warm up (imports of scipy.signal and friends, first calls): part of starting a worker
    from ride_sim.core import engine

    warm = engine.simulate_batch(model, _W["road"], 2, seed=0, duration_s=0.05, rate_hz=RATE,
                                 controller=_W["controller"], outputs=_W["outputs"])
    metrics_of(warm.outputs, RATE)


def metrics_of(y: np.ndarray, fs: float, sub: int = 10) -> dict[str, np.ndarray]:
    """Every metric of a batch of outputs y (n, N, len(SEGMENTS) + 2), ``sub`` realisations at a time."""
    from ride_sim.core import iso2631
    from ride_sim.analysis import metrics

    n = y.shape[0]
    ns = len(SEGMENTS)
    out = {k: np.empty((n, ns)) for k in METRIC_KEYS}
    for k in ("travel_peak", "travel_rms", "load_ratio_peak", "load_ratio_min"):
        out[k] = np.empty(n)
    for s in range(0, n, sub):
        block = y[s:s + sub]
        acc = np.ascontiguousarray(block[..., :ns].transpose(0, 2, 1))  # (b, segments, N)
        aw = iso2631.weight(acc, fs, "Wk")
        a_w = metrics.rms(aw)
        out["a_w"][s:s + sub] = a_w
        out["vdv"][s:s + sub] = metrics.vdv(aw, fs, weighting=None)
        out["mtvv"][s:s + sub] = metrics.mtvv(aw, fs, weighting=None)
        out["crest"][s:s + sub] = metrics.peak_abs(aw) / a_w
        travel = block[..., ns]
        out["travel_peak"][s:s + sub] = np.abs(travel).max(axis=-1)
        out["travel_rms"][s:s + sub] = metrics.rms(travel)
        lr = block[..., ns + 1]
        out["load_ratio_peak"][s:s + sub] = np.abs(lr).max(axis=-1)
        out["load_ratio_min"][s:s + sub] = lr.min(axis=-1)
    return out


class Generated:
    """Realisations ``seed`` .. ``seed + n - 1`` of a road, generated once by ``sample_batch``;
    hands ``simulate_batch`` the slice it asks for (same realisation numbers, same values)."""

    def __init__(self, z: np.ndarray, vz: np.ndarray, seed: int):
        self.z, self.vz, self.seed = z, vz, seed

    def sample_batch(self, t_s, contacts, n_realisations: int, seed: int):
        i = seed - self.seed
        if i < 0 or i + n_realisations > self.z.shape[0] or self.z.shape[-1] != len(t_s):
            raise ValueError(f"realisations {seed}..{seed + n_realisations - 1} were not generated")
        return self.z[i:i + n_realisations], self.vz[i:i + n_realisations]


def _task(args) -> dict:
    """One task: the road of ``count`` realisations in one ``sample_batch`` call (its phasors are
    shared by all of them), then ``simulate_batch`` and the metrics ``SUB_BATCH`` realisations at
    a time (smaller arrays: less fresh memory to fault in, which is slow in this VM)."""
    from ride_sim.core import engine

    start, count, keep = args
    model = _W["model"]
    t = engine.time_vector(_W["duration"], RATE)
    t0 = time.perf_counter()
    z, vz = _W["road"].sample_batch(t, model.contacts, count, SEED0 + start)
    t1 = time.perf_counter()
    loop_s = metrics_s = 0.0
    parts = []
    raw = {}
    road = Generated(z, vz, SEED0 + start)
    for s in range(0, count, SUB_BATCH):
        n_sub = min(SUB_BATCH, count - s)
        ta = time.perf_counter()
        batch = engine.simulate_batch(model, road, n_sub, seed=SEED0 + start + s, duration_s=_W["duration"],
                                      rate_hz=RATE, controller=_W["controller"], outputs=_W["outputs"], chunk=4)
        tb = time.perf_counter()
        parts.append(metrics_of(batch.outputs, RATE))
        tc = time.perf_counter()
        loop_s += tb - ta
        metrics_s += tc - tb
        raw.update({i: batch.outputs[i - start - s].copy() for i in keep if start + s <= i < start + s + n_sub})
    m = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return {"start": start, "count": count, "metrics": m, "raw": raw, "road_s": t1 - t0,
            "loop_s": loop_s, "metrics_s": metrics_s,
            "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "pid": os.getpid()}


def run_pool(n: int, workers: int, duration_s: float, keep: list[int], task_size: int) -> dict:
    """All n realisations through ``workers`` forked processes; wall times and merged results.

    Call in a process whose BLAS is single-threaded (see :func:`run_child`). The model, road and
    controller are built and warmed up here first (imports, first calls), so the forked workers
    start with them; that set-up is timed apart (``setup_s``).
    """
    t0 = time.perf_counter()
    _init(duration_s)
    t1 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
        tasks = [(s, min(task_size, n - s), keep) for s in range(0, n, task_size)]
        results = list(pool.map(_task, tasks))
        t_done = time.perf_counter()
    merged = {k: np.concatenate([r["metrics"][k] for r in results]) for k in results[0]["metrics"]}
    raw = {}
    for r in results:
        raw.update(r["raw"])
    rss: dict[int, float] = {}
    for r in results:
        rss[r["pid"]] = max(rss.get(r["pid"], 0.0), r["maxrss_mb"])
    return {"setup_s": t1 - t0, "total_s": t_done - t1, "road_cpu_s": sum(r["road_s"] for r in results),
            "loop_cpu_s": sum(r["loop_s"] for r in results), "metrics_cpu_s": sum(r["metrics_s"] for r in results),
            "metrics": merged, "raw": raw, "worker_rss_mb": rss,
            "parent_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def run_child(n: int, workers: int, duration_s: float, keep: list[int], task_size: int, work: Path) -> dict:
    """:func:`run_pool` in a fresh Python process with single-threaded BLAS (one process per core;
    two BLAS threads per process on two cores would only fight), results through a pickle."""
    out = work / f"batch_{workers}.pkl"
    env = single_blas_env()
    cmd = [sys.executable, "-m", "bench.batch", "--n", str(n), "--workers", str(workers),
           "--duration", str(duration_s), "--keep", ",".join(map(str, keep)), "--task-size", str(task_size),
           "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"batch child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    with out.open("rb") as f:
        result = pickle.load(f)
    result["process_s"] = wall
    return result


def _check(results: dict, keep: list[int], duration_s: float) -> float:
    """Batch outputs and metrics of the kept realisations against the per-step engine."""
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim.core import engine
    from ride_sim.analysis.metrics import segment_report
    from ride_sim.core.model import load_model

    model = load_model("quarter_car")
    controller = load_controller(CONTROLLER, model, RATE)
    names = [f"{s}.z.acc" for s in SEGMENTS] + list(EXTRA)
    cols = [model.output_index(nm) for nm in names]
    worst = 0.0
    m = results["metrics"]
    for i in keep:
        controller.reset()
        ref = engine.simulate(model, load_road("iso8608_C", seed=SEED0 + i), controller, duration_s=duration_s, rate_hz=RATE)
        check(ref.meta["limited_samples"] == 0, f"realisation {i} reached an actuator limit in the per-step run")
        worst = max(worst, check_close(model, f"batch realisation {i} vs engine.simulate", results["raw"][i],
                                       ref.outputs, columns=cols))
        report = segment_report({s: ref.output(f"{s}.z.acc") for s in SEGMENTS}, RATE)
        for j, s in enumerate(SEGMENTS):
            for key, rk in (("a_w", "weighted_rms_m_s2"), ("vdv", "vdv_m_s1_75"), ("mtvv", "mtvv_m_s2"),
                            ("crest", "crest_factor")):
                got, want = m[key][i, j], report[s][rk]
                check(abs(got - want) <= 1e-9 * abs(want), f"realisation {i} {s} {key}: batch {got!r} vs segment_report {want!r}")
        travel = ref.output("suspension.deflection")
        check(abs(m["travel_peak"][i] - np.abs(travel).max()) <= 1e-9 * np.abs(travel).max(), f"realisation {i} travel")
        lr = ref.output("tyre.load_ratio")
        check(abs(m["load_ratio_peak"][i] - np.abs(lr).max()) <= 1e-9 * np.abs(lr).max(), f"realisation {i} load ratio")
    # the realisations are different roads (not one road repeated)
    check(np.unique(np.round(m["a_w"][:, 0], 12)).size == m["a_w"].shape[0], "realisations are not distinct")
    return worst


def run(ctx) -> list[Figure]:
    quick = ctx.quick
    n = 40 if quick else 1000
    duration = 2.0 if quick else 10.0
    task_size = 20 if quick else 500  # one task per worker: the road's phasors once per worker
    keep = sorted({0, 1, n // 2, n - 1})
    sec = "2 batch"
    res2, probe2, att2 = ctx.measure("batch, 2 workers", lambda: run_child(n, 2, duration, keep, task_size, ctx.work))
    worst = _check(res2, keep, duration)
    res1, probe1, att1 = ctx.measure("batch, 1 worker (reference)",
                                     lambda: run_child(n, 1, duration, keep, task_size, ctx.work),
                                     retries=0 if quick else 1)
    for key in res2["metrics"]:
        check(np.array_equal(res1["metrics"][key], res2["metrics"][key]), f"1-worker and 2-worker {key} differ")
    # per-step reference for one realisation, to scale
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim.core import engine
    from ride_sim.core.model import load_model

    model = load_model("quarter_car")
    ctl = load_controller(CONTROLLER, model, RATE)
    t0 = time.perf_counter()
    engine.simulate(model, load_road("iso8608_C", seed=SEED0), ctl, duration_s=duration, rate_hz=RATE)
    per_step = time.perf_counter() - t0

    cpu = res2["road_cpu_s"] + res2["loop_cpu_s"] + res2["metrics_cpu_s"]
    share = {k: res2[f"{k}_cpu_s"] / cpu for k in ("road", "loop", "metrics")}
    rss = res2["worker_rss_mb"]
    parent_rss = res2["parent_rss_mb"]
    dominant = max(share, key=share.get)
    label = f"{n:,} realisations x {duration:g} s at 1 kHz, quarter_car + {CONTROLLER}, every metric"
    figs = [
        Figure(sec, f"{label}, 2 worker processes",
               f"**{res2['total_s']:.2f} s** wall (workers forked, road generated, loop run, metrics computed); "
               f"before that, once: imports and building + warming up model, road and controller "
               f"{res2['setup_s']:.2f} s; the whole Python process {res2['process_s']:.2f} s",
               f"1 worker: {res1['total_s']:.2f} s; per-step engine.simulate "
               f"{fmt_time(per_step)} per realisation = {per_step * n:.0f} s for {n:,}",
               f"<= {TARGET_S:g} s on 2 cores", res2["total_s"] <= TARGET_S, load_note(probe2, att2),
               f"checked realisations {keep} against engine.simulate: outputs to {worst:.1e}, metrics to 1e-9; "
               f"1 and 2 workers give identical metrics"),
        Figure(sec, "where the time goes (CPU seconds summed over the workers)",
               f"road generation {res2['road_cpu_s']:.2f} s ({100 * share['road']:.0f} %), closed loop "
               f"{res2['loop_cpu_s']:.2f} s ({100 * share['loop']:.0f} %), metrics {res2['metrics_cpu_s']:.2f} s "
               f"({100 * share['metrics']:.0f} %)",
               f"1 worker: road {res1['road_cpu_s']:.2f} s, loop {res1['loop_cpu_s']:.2f} s, metrics "
               f"{res1['metrics_cpu_s']:.2f} s", "", None, load_note(probe2, att2),
               f"the {'road generation' if dominant == 'road' else dominant} dominates"
               + (" (harmonic superposition: a (samples x 4,050) by (4,050 x 2 realisations) matrix product "
                  "per block, 1.6e11 flop for the whole batch)" if dominant == "road" else "")),
        Figure(sec, "peak memory (max RSS)",
               ", ".join(f"worker {i + 1}: {v:.0f} MB" for i, v in enumerate(rss.values()))
               + f"; parent {parent_rss:.0f} MB",
               f"1 worker: {max(res1['worker_rss_mb'].values()):.0f} MB", "", None, load_note(probe2, att2),
               f"a task is {task_size} realisations: their road {2 * task_size * int(duration * RATE) * 8 / 2**20:.0f} MB, "
               f"then outputs {SUB_BATCH} realisations at a time "
               f"({SUB_BATCH * int(duration * RATE) * (len(SEGMENTS) + len(EXTRA) + 1) * 8 / 2**20:.0f} MB)"),
    ]
    return figs


def _main() -> int:
    p = argparse.ArgumentParser(description="bench/batch.py worker entry: run_pool, pickle the result")
    p.add_argument("--n", type=int, required=True)
    p.add_argument("--workers", type=int, required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--keep", default="")
    p.add_argument("--task-size", type=int, required=True)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    keep = [int(x) for x in a.keep.split(",") if x]
    result = run_pool(a.n, a.workers, a.duration, keep, a.task_size)
    with a.out.open("wb") as f:
        pickle.dump(result, f)
    return 0


if __name__ == "__main__":  # python -m bench.batch (from the repository root), see run_child
    sys.exit(_main())
