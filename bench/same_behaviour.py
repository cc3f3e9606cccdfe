"""Behaviour unchanged across a restructuring: run the same commands with two revisions and compare.

    .venv/bin/python bench/same_behaviour.py OLD_REV [NEW_REV] [--work DIR]

Each revision is checked out as a detached git worktree in the work folder (NEW_REV defaults to
the working tree itself) and run with this venv's interpreter, with ``PYTHONPATH`` pointing at
that tree so its packages shadow the editable install. The same commands run under both, and
their results are compared:

- ``ride-sim --help`` and every command's ``--help``: text equal;
- ``model info`` of every shipped model: text equal;
- ``simulate --out`` for a set of models x controllers x roads (linear, semi-active, nonlinear):
  every array equal bit for bit, and the signal names equal;
- ``analyse --out`` of one bag (written once, by the new revision's offline engine): every
  Markdown and CSV file equal byte for byte once the bag's own path is taken out;
- ``sweep run --serial`` of a small sweep: every Parquet column equal, except the timing ones
  (metrics to 1e-12 relative: a sum may run in another order);
- ``run`` (lockstep, through the ROS nodes): the plant's state and measurement messages equal bit
  for bit; the other topics may differ by design between the revisions (their message layout).

Also reported, not compared: the per-step engine's speed under both (CPU time, interleaved runs).

Exit 0 when everything is equal, 1 when something differs (each difference printed on a line).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable

MODELS = ("quarter_car", "quarter_car_2dof", "quarter_car_wan_schimmels", "half_car", "full_car")
SIMULATE = [
    # (model, road, controller, extra arguments)
    ("quarter_car", "seed_sine_bump", "passive", []),
    ("quarter_car", "iso8608_C", "pid_seed", []),
    ("quarter_car", "iso8608_C", "pid_tuned", []),
    ("quarter_car", "iso8608_C", "skyhook", []),
    ("quarter_car", "iso8608_C", "skyhook_semi_active", ["--set", "actuators.suspension.semi_active=cdc"]),
    ("quarter_car", "iso8608_D", "lqr_clipped", ["--set", "actuators.suspension.semi_active=cdc"]),
    ("quarter_car", "iso8608_E", "pid_seed", ["--tyre-lift-off", "--bump-stops"]),
    ("quarter_car", "step", "pid_seed", ["--actuator-delay", "0"]),
    ("half_car", "seed_sine_bump", "pid_seed", []),
    ("half_car_wan_schimmels", "iso8608_C", "passive", []),
    ("full_car", "iso8608_C", "passive", []),
]
SWEEP = """name: same_behaviour
base: {model: quarter_car, road: iso8608_C, controller: pid_seed, duration_s: 2, rate_hz: 1000}
realisations: 2
axes:
  links.seat.stiffness_n_m: [40000, 80000]
  controller: [passive, pid_seed, skyhook]
"""
TIMING_COLUMNS = ("wall_s", "cpu_s", "road_s", "loop_s", "metrics_s")
#: sweep results: the metrics' largest relative difference allowed (a sum in another order)
SWEEP_RTOL = 1e-12


def _checkout(rev: str, work: Path) -> Path:
    if rev == "WORKTREE":
        return REPO
    tree = work / f"tree_{rev}"
    if not tree.exists():
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-f", str(tree), rev],
                       check=True, capture_output=True)
    return tree


def _ride_sim(tree: Path, args: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1", COLUMNS="100",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    done = subprocess.run([PY, "-m", "ride_sim.cli", *args], cwd=cwd, env=env, capture_output=True, text=True)
    if check and done.returncode != 0:
        raise RuntimeError(f"{tree.name}: ride-sim {' '.join(args)}: exit {done.returncode}: "
                           f"{done.stderr.strip().splitlines()[-1:]}")
    return done


_WALK = """
import argparse, json
from ride_sim.cli import build_parser

def walk(parser, path):
    yield path
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                if name not in action._name_parser_map or sub is not action._name_parser_map[name] \
                        or name in seen.get(id(sub), ()):
                    continue
                seen.setdefault(id(sub), set()).add(name)
                if len(seen[id(sub)]) == 1:  # an alias (analyze) is the same parser
                    yield from walk(sub, [*path, name])

seen = {}
print(json.dumps(list(walk(build_parser(), []))))
"""


def _commands(tree: Path, cwd: Path) -> list[list[str]]:
    """Every command path of the CLI, e.g. ['sweep', 'run'], walked through its argparse parsers."""
    import json

    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([PY, "-c", _WALK], cwd=cwd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def _text_difference(label: str, a: str, b: str, old: Path, new: Path) -> list[str]:
    """[] when equal once each tree's own path is written TREE; else the label and the changed lines."""
    import difflib

    a, b = a.replace(str(old), "TREE"), b.replace(str(new), "TREE")
    if a == b:
        return []
    changed = [line for line in difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0)
               if line[:1] in "+-" and not line.startswith(("+++", "---"))]
    return [f"{label} differs:" + "".join(f"\n      {line}" for line in changed[:12])]


def compare_help(old: Path, new: Path, cwd: Path) -> list[str]:
    bad = []
    paths_old, paths_new = _commands(old, cwd), _commands(new, cwd)
    if paths_old != paths_new:
        bad.append(f"the commands differ: only old {[p for p in paths_old if p not in paths_new]}, "
                   f"only new {[p for p in paths_new if p not in paths_old]}")
    for path in paths_old:
        a = _ride_sim(old, [*path, "--help"], cwd).stdout
        b = _ride_sim(new, [*path, "--help"], cwd, check=False).stdout
        bad += _text_difference(f"ride-sim {' '.join(path)} --help", a, b, old, new)
    return bad


def compare_model_info(old: Path, new: Path, cwd: Path) -> list[str]:
    bad = []
    for m in MODELS:
        bad += _text_difference(f"model info {m}", _ride_sim(old, ["model", "info", m], cwd).stdout,
                                _ride_sim(new, ["model", "info", m], cwd).stdout, old, new)
    return bad


def compare_simulate(old: Path, new: Path, work: Path) -> list[str]:
    import numpy as np

    bad = []
    for i, (model, road, controller, extra) in enumerate(SIMULATE):
        args = ["simulate", "--model", model, "--road", road, "--controller", controller, "--duration", "2",
                *extra, "--overwrite"]
        out = {}
        for side, tree in (("old", old), ("new", new)):
            path = work / f"sim_{i}_{side}.npz"
            _ride_sim(tree, [*args, "--out", str(path)], work)
            out[side] = np.load(path, allow_pickle=False)
        a, b = out["old"], out["new"]
        label = f"simulate {model} {road} {controller} {' '.join(extra)}".strip()
        if sorted(a.files) != sorted(b.files):
            bad.append(f"{label}: arrays differ: only old {sorted(set(a.files) - set(b.files))[:5]}, "
                       f"only new {sorted(set(b.files) - set(a.files))[:5]}")
            continue
        for name in a.files:
            if a[name].dtype.kind in "fiub" and not np.array_equal(a[name], b[name]):
                bad.append(f"{label}: {name} differs (max |diff| {np.max(np.abs(a[name] - b[name])):.3g})")
                break
    return bad


def compare_analyse(old: Path, new: Path, work: Path) -> list[str]:
    """Both revisions analyse the bag the old one recorded (``compare_run``'s): old bags stay readable."""
    bag = work / "run_old"
    if not bag.exists():
        _run(old, bag, work)
    bad = []
    texts = {}
    for side, tree in (("old", old), ("new", new)):
        out = work / f"analyse_{side}"
        _ride_sim(tree, ["analyse", str(bag), "--out", str(out), "--overwrite", "--no-figures"], work)
        texts[side] = {p.relative_to(out).as_posix(): p.read_text().replace(str(bag), "BAG")
                       for p in sorted(out.rglob("*")) if p.suffix in (".md", ".csv")}
    if sorted(texts["old"]) != sorted(texts["new"]):
        bad.append(f"analyse writes other files: old {sorted(texts['old'])}, new {sorted(texts['new'])}")
    for name in sorted(set(texts["old"]) & set(texts["new"])):
        if texts["old"][name] != texts["new"][name]:
            bad.append(f"analyse: {name} differs")
    return bad


def compare_sweep(old: Path, new: Path, work: Path) -> list[str]:
    import numpy as np
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    sweep = work / "sweep.yaml"
    sweep.write_text(SWEEP)
    tables = {}
    for side, tree in (("old", old), ("new", new)):
        out = work / f"sweep_{side}.parquet"
        _ride_sim(tree, ["sweep", "run", str(sweep), "--out", str(out), "--serial", "--overwrite", "--quiet"], work)
        table = pq.read_table(out)
        tables[side] = table.take(pc.sort_indices(table, [("case_id", "ascending")])).to_pydict()
    a, b = tables["old"], tables["new"]
    if list(a) != list(b):
        return [f"sweep: columns differ: only old {sorted(set(a) - set(b))}, only new {sorted(set(b) - set(a))}"]
    bad = []
    worst = 0.0
    for col in a:
        if col in TIMING_COLUMNS or col.endswith("_cpu_s") or a[col] == b[col]:
            continue
        x, y = np.array(a[col], dtype=object), np.array(b[col], dtype=object)
        numeric = all(isinstance(v, float) for v in [*a[col], *b[col]])
        if not numeric:
            bad.append(f"sweep: column {col} differs")
            continue
        x, y = x.astype(float), y.astype(float)
        same_nan = np.array_equal(np.isnan(x), np.isnan(y))
        ok = ~np.isnan(x)
        rel = float(np.max(np.abs(x[ok] - y[ok]) / np.maximum(np.abs(x[ok]), 1e-300), initial=0.0))
        worst = max(worst, rel)
        if not same_nan or rel > SWEEP_RTOL:
            bad.append(f"sweep: column {col} differs (largest relative difference {rel:.2e})")
    if worst:
        print(f"  sweep: metrics equal to {worst:.1e} relative (not bit for bit; allowed {SWEEP_RTOL:g})")
    return bad


def _run(tree: Path, bag: Path, work: Path) -> Path:
    _ride_sim(tree, ["run", "--model", "quarter_car", "--road", "iso8608_C", "--controller", "pid_seed",
                     "--duration", "1", "--bag", str(bag), "--overwrite", "--quiet"], work)
    return bag


def compare_run(old: Path, new: Path, work: Path) -> list[str]:
    import numpy as np

    from ride_sim.bagio import BagReader  # (this interpreter's ride_sim reads both bags)

    bags = {}
    for side, tree in (("old", old), ("new", new)):
        bags[side] = _run(tree, work / f"run_{side}", work)
    bad = []
    with BagReader(bags["old"]) as a, BagReader(bags["new"]) as b:
        for topic in ("/ride_sim/state", "/ride_sim/sensors", "/ride_sim/outputs"):
            if topic not in a.topics or topic not in b.topics:
                bad.append(f"run: {topic} missing in {'old' if topic not in a.topics else 'new'}")
                continue
            x, y = a.read_joint_states(topic), b.read_joint_states(topic)
            if list(x.names) != list(y.names) or not np.array_equal(x.position, y.position) \
                    or not np.array_equal(x.stamps_s, y.stamps_s):
                bad.append(f"run: {topic} differs")
    return bad


_TIME_STEPS = """
import json, sys, time
from ride_sim.core import engine
from ride_sim.core.model import load_model
from ride_controller import controller_named
from ride_road import load_road

out = {}
for controller in ("passive", "pid_seed"):
    model = load_model("quarter_car")
    road = load_road("iso8608_C")
    ctl = controller_named(controller, model, 1000.0)
    engine.simulate(model, road, ctl, duration_s=0.2, rate_hz=1000.0)  # warm
    t0 = time.process_time()
    engine.simulate(model, road, ctl, duration_s=5.0, rate_hz=1000.0)
    out[controller] = 5000 / (time.process_time() - t0)
print(json.dumps(out))
"""


def per_step_speed(old: Path, new: Path, rounds: int = 5) -> dict[str, dict[str, float]]:
    """Per-step engine.simulate steps per CPU second, old and new interleaved; the best of ``rounds``."""
    import json

    best: dict[str, dict[str, float]] = {"old": {}, "new": {}}
    for _ in range(rounds):
        for side, tree in (("old", old), ("new", new)):
            env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1")
            done = subprocess.run([PY, "-c", _TIME_STEPS], env=env, capture_output=True, text=True, check=True)
            for name, rate in json.loads(done.stdout).items():
                best[side][name] = max(best[side].get(name, 0.0), rate)
    return best


CHECKS = {"help": compare_help, "model_info": compare_model_info, "simulate": compare_simulate,
          "run": compare_run, "analyse": compare_analyse, "sweep": compare_sweep}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", help="the revision before (a git revision)")
    p.add_argument("new", nargs="?", default="WORKTREE", help="the revision after (default: the working tree)")
    p.add_argument("--work", type=Path, help="work folder (default: a temporary one, removed)")
    p.add_argument("--only", action="append", choices=sorted([*CHECKS, "speed"]),
                   help="only this check (repeatable); speed is reported, not compared")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="same_behaviour_") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        old, new = _checkout(args.old, work), _checkout(args.new, work)
        differences = []
        for name, check in CHECKS.items():
            if args.only and name not in args.only:
                continue
            try:
                found = check(old, new, work)
            except RuntimeError as exc:  # a command failed under one revision
                found = [str(exc)]
            print(f"{name}: {'equal' if not found else f'{len(found)} difference(s)'}", flush=True)
            for line in found:
                print(f"  {line}", flush=True)
            differences += found
        if not args.only or "speed" in args.only:
            speed = per_step_speed(old, new)
            for name in speed["old"]:
                a, b = speed["old"][name], speed["new"][name]
                print(f"speed (per-step engine.simulate, quarter_car + {name}, steps per CPU second, best of 5): "
                      f"old {a:,.0f}, new {b:,.0f} ({100 * (b / a - 1):+.1f} %)")
        if not args.work:
            for tree in (old, new):
                if tree != REPO:
                    subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                                   capture_output=True)
    return 1 if differences else 0


if __name__ == "__main__":
    sys.exit(main())
