"""``ride-sim sweep ...``: design studies from a sweep file (docs/SWEEPS.md)."""

from __future__ import annotations

import argparse
import functools
import math
import sys
from pathlib import Path
from typing import Any, Callable

from ride_sim.core import console
from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import choose_domain
from ride_sim.cli.common import check_cluster_options, hertz, metres_per_second, names_help, seconds, shipped, whole_number


def _cmd_check(args: argparse.Namespace) -> int:
    from ride_sim.sweep.check import load_sweep

    spec = load_sweep(args.file)
    axes = ", ".join(f"{a.key} ({len(a.values) if a.values is not None else 'range'})" for a in spec.axes) or "none"
    print(f"{args.file}: sweep '{spec.name}' is valid: {spec.n_cases:,} cases = {spec.n_designs:,} designs x "
          f"{len(spec.conditions)} condition(s) x {spec.realisations} road realisation(s); sampling {spec.method}; "
          f"design axes {axes}; aggregate {spec.aggregate}")
    if spec.legacy_conditions:
        print(f"{args.file}: note: no conditions: in the file, so the axes {', '.join(spec.legacy_conditions)} are "
              "taken as operating conditions with equal weights (the report ranks designs over them), not as design "
              "variables")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import output_file
    from ride_sim.sweep.check import load_sweep
    from ride_sim.sweep.runner import run_sweep

    if args.serial and (args.scheduler or args.workers):
        raise ConfigError("--serial runs in this process: no --scheduler or --workers with it", key="--serial")
    scheduler = check_cluster_options(args.scheduler, args.workers)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ConfigError(f"must be >= 1, got {args.chunk_size}", key="--chunk-size")
    if args.resume and args.overwrite:
        raise ConfigError("--resume completes the result, --overwrite replaces it: give one", key="--resume")
    # an existing result is refused by run_sweep unless --resume or --overwrite (it says which)
    out = output_file(args.out, option="--out", overwrite=args.overwrite, suffixes=[".parquet"], replaceable=True)
    spec = load_sweep(args.file)  # every problem with the file: one line, exit 2, before any work
    summary = run_sweep(spec, Path(out), scheduler=scheduler, n_workers=args.workers, serial=args.serial,
                        chunk_size=args.chunk_size, resume=args.resume, overwrite=args.overwrite,
                        drop_foreign=args.drop_foreign, allow_large=args.allow_large,
                        stream=None if args.quiet else sys.stderr)
    if summary.dropped:
        print(f"{out}: dropped {summary.dropped:,} row(s) of the earlier result that are no case of {args.file}")
    statuses = ", ".join(f"{n:,} {s}" for s, n in sorted(summary.statuses.items())) or "none"
    print(f"{out}: {summary.rows:,} of {summary.total:,} cases; this run computed {summary.computed:,} "
          f"({statuses}) in {summary.wall_s:.1f} s ({summary.startup_s:.1f} s start-up; {summary.cases_per_s:.1f} "
          f"cases/s after it; {summary.where})")
    if summary.lost:
        for reason in summary.lost_reasons[:5]:
            sys.stderr.write(f"ride-sim: warning: lost {reason}\n")
        why = f"{summary.stopped}: " if summary.stopped else ""
        sys.stderr.write(f"ride-sim: error: {why}{summary.lost:,} cases were lost: rerun with --resume\n")
        return 1
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import input_path, output_folder
    from ride_sim.sweep.report import parse_aggregate, write_report

    if args.verify is not None and args.verify < 1:
        raise ConfigError(f"must be >= 1, got {args.verify}", key="--verify")
    if args.domain_id is not None and args.verify is None:
        raise ConfigError("is for the --verify runs", key="--domain-id")
    domain = choose_domain(args.domain_id, default=None)  # as `ride-sim run`: the rule of ride_sim.ros.domains
    result = input_path(args.result, option="RESULT", what="file")
    out = output_folder(args.out, option="--out", create=False)  # created with the finished report
    if args.envelope < 0:
        raise ConfigError(f"must be >= 0, got {args.envelope}", key="--envelope")
    how = parse_aggregate(args.aggregate)
    extra, names = None, ()
    if args.verify:
        from ride_sim.app.cosim import run as run_cosim
        from ride_sim.sweep.verify import best_case_ids, verify

        names = ("verify",)

        def extra(folder: Path, summary: dict) -> list:
            ids = best_case_ids(summary["designs_obj"], summary["ranking"], args.verify)
            return verify(Path(result), ids, run_cosim, folder / "verify", domain_id=domain.domain_id)

    summary = write_report(Path(result), Path(out), limit_pairs=args.limit or (), overwrite=args.overwrite,
                           envelope=args.envelope, extra=extra, extra_names=names, how=how)
    limits = ", ".join(f"{k} <= {v:g}" for k, v in summary["limits"].items()) or "none"
    print(f"{out}: report.html, pareto.png, effects.png, designs.csv, conditions.csv: {summary['designs']:,} designs, "
          f"{summary['pareto']} on the Pareto front, {summary['within_limits']:,} within the limits ({limits}, on the "
          f"aggregate: {summary['aggregate']})")
    print(f"{out}: {summary['note']}")
    not_compared = sum(1 for r in summary["envelope"] if r[6] is None)
    if not_compared:
        print(f"{out}: {not_compared} of {len(summary['envelope'])} Pareto-front design(s) not compared with the "
              "envelope (the reason is in report.html and designs.csv)")
    if args.verify:
        from ride_sim.sweep.verify import TOLERANCE

        if domain.domain_id is not None:
            print(f"verify: {domain.describe()}", flush=True)
        checks = summary["extra"] or []
        if len(checks) < args.verify:
            print(f"verify: {len(checks)} design(s) within the limits, fewer than the {args.verify} asked for")
        failed = 0
        for v in checks:
            state = "equal" if v["ok"] else "**DIFFERENT**"
            bag = Path(out) / "verify" / Path(v["bag"]).name
            print(f"verify case {v['case_id']}: co-simulation bag vs sweep row: {state}, largest relative difference "
                  f"{v['max_difference']:.3g}{' in ' + v['worst_column'] if v.get('worst_column') else ''} "
                  f"(tolerance {TOLERANCE:g}){'; ' + v['message'] if v['message'] else ''}; bag {bag}")
            failed += not v["ok"]
        if failed:
            sys.stderr.write(f"ride-sim: error: {failed} verified case(s) differ from the sweep\n")
            return 1
    return 0


def _cmd_best(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import input_path
    from ride_sim.sweep.report import (LABELS, METRICS, SPREAD, best_designs, conditions_note, load_designs, parse_aggregate,
                                spread_rows, within_limits)

    if args.count < 1:
        raise ConfigError(f"must be >= 1, got {args.count}", key="--count")
    how = parse_aggregate(args.aggregate)
    result = input_path(args.result, option="RESULT", what="file")
    _, spec, axes, limits, d = load_designs(Path(result), args.limit or (), how)
    ranking = best_designs(d, within_limits(d, limits))
    limit_text = ", ".join(f"{k} <= {v:g}" for k, v in limits.items()) or "none"
    shown = ranking[:args.count]
    print(f"{result}: {len(ranking):,} of {d.n:,} designs within the limits ({limit_text}); the best "
          f"{len(shown)} by head a_w ({d.aggregate} over {len(d.conditions)} condition(s)):")
    print(conditions_note(spec, d.aggregate))
    print()
    cols = list(METRICS) + [k for k in limits if k not in METRICS]  # and the per-element columns limited
    print("| rank | " + " | ".join(axes + cols) + " | cases |")
    print("|---" * (len(axes) + len(cols) + 2) + "|")
    for rank, i in enumerate(shown, 1):
        values = [f"{v:g}" if isinstance(v, float) else str(v) for v in (d.values[a][i] for a in axes)]
        ids = d.case_ids[i]
        print(f"| {rank} | " + " | ".join(values + [f"{d.metrics[c][i]:.4g}" for c in cols])
              + f" | {ids[0]}{f'..{ids[-1]}' if len(ids) > 1 else ''} |")
    if shown:
        print()
        print("Spread over the road realisations: mean +- half-width of the 95 % confidence interval of the mean "
              "(t-distribution), per condition:")
        print()
        print("| design rank | condition | weight | realisations | " + " | ".join(LABELS[m] for m in SPREAD) + " |")
        print("|---" * (4 + len(SPREAD)) + "|")
        rank = {i: r for r, i in enumerate(shown, 1)}
        for r in spread_rows(d, shown):
            cells = []
            for k in range(len(SPREAD)):
                mean, half = r[4 + 2 * k], r[5 + 2 * k]
                cells.append("-" if not math.isfinite(mean) else
                             f"{mean:.4g} +- {half:.2g}" if math.isfinite(half) else f"{mean:.4g}")
            print(f"| {rank[r[0]]} | {r[1]} | {r[2]:.3g} | {r[3]} | " + " | ".join(cells) + " |")
    return 0


def _cmd_envelope(args: argparse.Namespace) -> int:
    from ride_sim.core.config import parse_overrides
    from ride_sim.core.model import load_model
    from ride_sim.sweep.envelope import Envelope, controller_distance, road_intensity

    for key, value in (("--speed", args.speed), ("--rate", args.rate), ("--simulate-s", args.simulate_s)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"must be a positive number, got {value:g}", key=key)
    sets = parse_overrides(args.set)  # VALUE as YAML: 20000 a number, cdc a name
    if sets:  # every key and value checked on the model before the table starts
        load_model(args.model, overrides=sets)
    # the envelope is of the designs' plant with a force actuator: every override but a semi-active damper
    plant_sets = {k: v for k, v in sets.items() if not k.startswith("actuators.") or ".semi_active" not in k}
    env = Envelope(load_model(args.model, overrides=plant_sets or None), args.rate, road_intensity(args.road),
                   args.speed)
    print("| controller | r.m.s. from | head a_w (m/s^2) | tyre load ratio r.m.s. | travel r.m.s. (mm) | force r.m.s. (N) "
          "| envelope's best head a_w (m/s^2) | distance from the envelope |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.controller or ["passive", "pid_seed", "pid_tuned", "skyhook", "groundhook", "lqr"]:
        r = controller_distance(env, name, simulate_s=args.simulate_s, model_set=sets or None)
        rms, gap = r["rms"], r["gap"]
        force = max(rms.force_rms_n.values(), default=0.0)
        print(f"| {name} | {r['how']} | {rms.head_a_w_m_s2:.3f} | {rms.tyre_load_ratio_rms:.3f} | "
              f"{1e3 * rms.suspension_travel_rms_m:.1f} | {force:.0f} | {gap['dual_bound_a_w_m_s2']:.3f} | "
              f"{100 * gap['gap']:.0f} %{'' if gap['converged'] else ' (dual not converged)'} |", flush=True)
    return 0


def _no_serial_with_a_cluster(args: argparse.Namespace) -> str | None:
    """``--serial`` alone, or ``--scheduler`` / ``--workers`` well formed; the scheduler address."""
    if args.serial and (args.scheduler or args.workers):
        raise ConfigError("--serial runs in this process: no --scheduler or --workers with it",
                          key="--serial")
    return check_cluster_options(args.scheduler, args.workers)


def _cmd_optimise(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import output_file
    from ride_sim.sweep.check import load_sweep
    from ride_sim.sweep.optimise import (
        StudyInterrupted, StudyStopped, run_optimise, search_space, settings_for,
    )

    scheduler = _no_serial_with_a_cluster(args)
    if args.trials is not None and args.trials < 1:
        raise ConfigError(f"must be >= 1, got {args.trials}", key="--trials")
    if args.resume and args.overwrite:
        raise ConfigError("--resume completes the study, --overwrite replaces it: give one",
                          key="--resume")
    # an existing result or parts are refused by run_optimise unless --resume or --overwrite
    out = output_file(args.out, option="--out", overwrite=args.overwrite, suffixes=[".parquet"],
                      replaceable=True)
    spec = load_sweep(args.file)  # every problem with the file: one line, exit 2, before any work
    settings = settings_for(spec, args.trials, args.seed)
    search_space(spec)  # (no design axes: refused before a cluster starts)
    try:
        summary = run_optimise(spec, Path(out), settings, scheduler=scheduler,
                               n_workers=args.workers, serial=args.serial, resume=args.resume,
                               overwrite=args.overwrite, stream=None if args.quiet else sys.stderr)
    except StudyInterrupted as exc:  # the trials done are kept: --resume completes the study
        console.fresh_line()
        sys.stderr.write(f"ride-sim: {exc}\n")
        return 130
    except StudyStopped as exc:
        console.error(str(exc))
        return 1
    states = ", ".join(f"{n} {s}" for s, n in sorted(summary.states.items()))
    limits = ", ".join(f"{k} <= {v:g}" for k, v in spec.limits.items()) or "none"
    resumed = f", {summary.resumed} of them from the earlier run" if summary.resumed else ""
    print(f"{out}: {summary.trials} trials{resumed} ({states}; {summary.repeats} repeated an "
          f"earlier design), {summary.feasible} within the limits ({limits}); objectives "
          f"{', '.join(settings.objectives)} ({spec.aggregate} over {len(spec.conditions)} "
          f"condition(s)), seed {settings.seed}, in {summary.wall_s:.1f} s ({summary.where})")
    if not summary.best:
        print(f"{out}: no trial within the limits")
        return 0
    what = ("best feasible trial" if len(settings.objectives) == 1
            else "feasible Pareto-optimal trials")
    print(f"{out}: {what} (check with `ride-sim sweep report {out} --out DIR --verify K`):")
    print()
    print("| trial | " + " | ".join(spec.axis_keys + list(settings.objectives)) + " |")
    print("|---" * (1 + len(spec.axis_keys) + len(settings.objectives)) + "|")
    for b in summary.best:
        cells = [f"{v:.6g}" if isinstance(v, float) else str(v) for v in b["params"].values()]
        cells += [f"{b['values'][o]:.4g}" for o in settings.objectives]
        print(f"| {b['trial']} | " + " | ".join(cells) + " |")
    return 0


def _cmd_sobol(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import output_folder
    from ride_sim.sweep.check import load_sweep
    from ride_sim.sweep.sobol import DEFAULT_SAMPLES, SHOWN, check_samples, inputs_of, run_sobol

    scheduler = _no_serial_with_a_cluster(args)
    if args.seed < 0:
        raise ConfigError(f"must be >= 0, got {args.seed}", key="--seed")
    if args.samples is not None:
        check_samples(args.samples)
    out = output_folder(args.out, option="--out", create=False)  # created with the finished files
    spec = load_sweep(args.file)
    samples = args.samples
    if samples is None:
        samples = spec.samples if spec.method == "sobol" and spec.samples else DEFAULT_SAMPLES
    check_samples(samples)
    inputs_of(spec)
    summary = run_sobol(spec, Path(out), samples=samples, seed=args.seed, scheduler=scheduler,
                        n_workers=args.workers, serial=args.serial, overwrite=args.overwrite,
                        stream=None if args.quiet else sys.stderr)
    print(f"{out}: sobol.csv, sobol.png, cases.parquet: {summary.designs:,} designs x "
          f"{summary.cases // max(1, summary.designs)} case(s) in {summary.wall_s:.1f} s "
          f"({summary.where}); indices of the {spec.aggregate} over {len(spec.conditions)} "
          "condition(s), +- the half-width of the 95 % confidence interval")
    print()
    print("| metric | axis | S1 | ST |")
    print("|---|---|---|---|")
    for r in (r for r in summary.rows if r["metric"] in SHOWN):
        text = (f"{r['S1']:.3f} +- {r['S1_conf']:.3f} | {r['ST']:.3f} +- {r['ST_conf']:.3f}"
                if not r["note"] else f"- | - ({r['note']})")
        print(f"| {r['metric']} | {r['axis']} | {text} |")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from ride_sim.cli.paths import input_path, output_file
    from ride_sim.sweep.export import netcdf_engine, to_dataset, write_netcdf

    result = input_path(args.result, option="RESULT", what="file")
    out = output_file(args.out, option="--out", overwrite=args.overwrite, suffixes=[".nc"])
    engine = netcdf_engine()
    ds = to_dataset(result)
    write_netcdf(ds, Path(out), engine)
    dims = ", ".join(f"{k} {v}" for k, v in ds.sizes.items())
    print(f"{out}: xarray Dataset as netCDF ({engine}): dimensions {dims}; "
          f"{len(ds.data_vars)} variables")
    return 0

def _in_memory(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``func`` with MemoryError as one line that names what to make smaller (the general message's
    advice, --allow-large, is not what helps here)."""
    @functools.wraps(func)
    def wrapper(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except MemoryError:
            console.error(f"sweep {args.sweep_command}: out of memory: this machine cannot hold the sweep's work "
                          "(fewer cases or a shorter duration_s; for run also fewer --workers or a smaller --chunk-size)")
            return 1
    return wrapper


def add_sweep_commands(sub: Any) -> None:
    p = sub.add_parser("sweep", help="design studies over models, roads, speeds, controllers and parameters",
                       description="Design studies from a sweep file (docs/SWEEPS.md), on Dask.")
    ssub = p.add_subparsers(dest="sweep_command", required=True, metavar="COMMAND", parser_class=type(p))
    c = ssub.add_parser("check", help="check a sweep file and count its cases (no work)",
                        description="Parse and check a sweep file as `sweep run` does before any work: "
                                    "every axis value is applied to the base scenario and its closed loop "
                                    "checked for stability.")
    c.add_argument("file", help="sweep file (YAML)")
    c.set_defaults(func=_in_memory(_cmd_check))
    r = ssub.add_parser(
        "run", help="run a sweep on Dask into one Parquet file",
        description="Run every case of a sweep file: on a distributed.LocalCluster on 127.0.0.1 (one worker "
                    "per core, one thread each, single-threaded BLAS) by default, or on an existing Dask "
                    "cluster with --scheduler. One Parquet row per case, written chunk by chunk; an "
                    "interrupted run is completed, and a grown sweep file's new cases added, with --resume. "
                    "The estimated result size, memory and time are printed first; a run over the free "
                    "disk or the memory is refused unless --allow-large. Exit 0 when every case has a row, 1 when "
                    "cases were lost (rerun with --resume), 2 for a bad file or option.")
    r.add_argument("file", help="sweep file (YAML)")
    r.add_argument("--out", "-o", required=True, metavar="RESULT.parquet", help="the result file")
    r.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    r.add_argument("--workers", type=whole_number, metavar="N", help="local cluster: N worker processes (default: one per core)")
    r.add_argument("--serial", action="store_true", help="no Dask: every chunk in this process, one after another")
    r.add_argument("--chunk-size", type=whole_number, metavar="N",
                   help="cases per task (default: up to 64, at least 16 chunks, rounded up to all realisations of a condition)")
    r.add_argument("--resume", action="store_true", help="complete an interrupted run: compute only the missing cases")
    r.add_argument("--overwrite", action="store_true", help="replace an existing result")
    r.add_argument("--drop-foreign", action="store_true",
                   help="--resume: drop the rows of the existing result that are no case of the sweep file "
                        "(values or conditions removed from it; refused without this option)")
    r.add_argument("--allow-large", action="store_true",
                   help="run even when the estimate is over the free disk at --out or the memory available")
    r.add_argument("--quiet", "-q", action="store_true", help="no estimate line, no progress bar")
    r.set_defaults(func=_in_memory(_cmd_run))
    rep = ssub.add_parser(
        "report", help="Pareto front, each axis's effect and the best designs of a sweep's result",
        description="From a sweep's result, per design aggregated over the operating conditions (the sweep file's "
                    "aggregate:, or --aggregate): the Pareto front of head a_w against r.m.s. tyre load ratio and "
                    "peak suspension travel, each axis's effect, the best designs under the limits (the sweep file's "
                    "limits:, and --limit) with their spread over the road realisations, as PNG figures, CSVs of "
                    "the designs and of each design's conditions, and one HTML page in DIR.")
    rep.add_argument("result", metavar="RESULT", help="a sweep result (.parquet)")
    rep.add_argument("--out", "-o", required=True, metavar="DIR", help="folder for the report (created)")
    rep.add_argument("--limit", action="append", metavar="KEY=VALUE",
                     help="a limit on a design's aggregate over the conditions, e.g. suspension_travel_peak_m=0.08 "
                          "(repeatable)")
    rep.add_argument("--overwrite", action="store_true", help="replace an earlier report in DIR")
    rep.add_argument("--aggregate", metavar="HOW", help="over the conditions: mean (weighted), worst or a weighted "
                                                        "percentile such as p90 (default: the sweep file's aggregate:)")
    rep.add_argument("--envelope", type=whole_number, default=5, metavar="N",
                     help="compare the N Pareto-front designs of lowest head a_w with the LQ envelope (default 5; 0: none)")
    rep.add_argument("--verify", type=whole_number, metavar="K",
                     help="rerun the K best designs (the report's ranking: within the limits, lowest aggregate head a_w; "
                          "each design's first case) through the ROS co-simulation (lockstep) into DIR/verify and "
                          "check that the bag's metrics equal the sweep's to 1e-9 (exit 1 if not)")
    rep.add_argument("--domain-id", type=whole_number, metavar="N",
                     help="--verify: run in this ROS domain (default ROS_DOMAIN_ID when set, else a free one)")
    rep.set_defaults(func=_in_memory(_cmd_report))
    b = ssub.add_parser("best", help="the best designs of a sweep's result (the report's ranking), as a table",
                        description="The designs within every limit (the sweep file's limits:, and --limit), lowest "
                                    "aggregate head a_w over the conditions first: the ranking of `sweep report`'s "
                                    "best designs and of --verify. Markdown tables: each design's aggregates and "
                                    "cases, then its spread over the road realisations per condition (95 % "
                                    "confidence interval of the mean).")
    b.add_argument("result", metavar="RESULT", help="a sweep result (.parquet)")
    b.add_argument("--limit", action="append", metavar="KEY=VALUE", help="as for report (repeatable)")
    b.add_argument("--count", "-n", type=whole_number, default=10, metavar="N", help="designs to list (default 10)")
    b.add_argument("--aggregate", metavar="HOW", help="as for report: mean, worst or pNN (default: the sweep file's)")
    b.set_defaults(func=_in_memory(_cmd_best))
    _add_study_commands(ssub)
    e = ssub.add_parser(
        "envelope", help="each controller's distance from the LQ envelope (the best any controller can do)",
        description="The envelope of LQ-optimal full-state feedback (ride_sim/sweep/envelope.py) for a one-contact "
                    "model on an ISO 8608 road of white road velocity, and for each controller: its r.m.s. head "
                    "a_w, tyre load ratio, travel and force on that road (Lyapunov; simulated when the loop is not "
                    "linear), the lowest head a_w of any controller with no more tyre load, travel and force r.m.s. "
                    "(force: at least a third of the limit), and 1 - that / its own a_w. A Markdown table.")
    e.add_argument("--model", default="quarter_car", help=f"a model with one contact: shipped ({names_help('models')}"
                                                          "; the one-contact ones) or a path (default quarter_car)")
    iso = [name for name in shipped("roads") if name.startswith("iso8608_")]
    e.add_argument("--road", default="C", help=f"ISO 8608 class letter (A-H) or ISO road name (one of: {', '.join(iso)}"
                                               "; default C)")
    e.add_argument("--speed", type=metres_per_second, default=20.0, help="m/s (default 20)")
    e.add_argument("--rate", type=hertz, default=1000.0, help="loop rate, Hz (default 1000)")
    e.add_argument("--controller", action="append", metavar="NAME",
                   help=f"shipped controller ({names_help('controllers')}) or path; repeatable (default: the linear "
                        "shipped ones)")
    e.add_argument("--set", action="append", metavar="KEY=VALUE", help="model override for the designs, e.g. "
                   "links.seat.stiffness_n_m=20000 or actuators.suspension.semi_active=cdc (VALUE read as YAML; "
                   "the envelope's plant takes every override but a semi-active damper; repeatable)")
    e.add_argument("--simulate-s", type=seconds, default=120.0, help="length of a simulated run (default 120 s)")
    e.set_defaults(func=_in_memory(_cmd_envelope))


def _add_cluster_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    p.add_argument("--workers", type=whole_number, metavar="N",
                   help="local cluster: N worker processes (default: one per core)")
    p.add_argument("--serial", action="store_true",
                   help="no Dask: every case in this process (the same results)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")


def _add_study_commands(ssub: Any) -> None:
    """``sweep optimise``, ``sweep sobol`` and ``sweep export`` (docs/SWEEPS.md)."""
    o = ssub.add_parser(
        "optimise", help="Optuna over a sweep file's design axes, on the sweep's Dask cluster",
        description="Optuna (TPE by default) over the design axes of a sweep file (ranges "
                    "continuous, lists categorical): each trial is one design on every condition "
                    "and realisation, its objectives the file's aggregate over the conditions of "
                    "optimise.objectives (default head_a_w_m_s2; several: multi-objective), the "
                    "file's limits its constraints. Trials run in batches on a LocalCluster (or "
                    "--scheduler), told in trial order: the same seed gives the same trials. The "
                    "result is a sweep result with trial, trial_state and trial_feasible columns "
                    "(sweep report, best, --verify and export read it). An interrupted or "
                    "failed study keeps its trials' rows: --resume completes it, equal to an "
                    "uninterrupted run. Exit 0 when done, 1 when stopped by an error, 130 when "
                    "interrupted, 2 for a bad file or option. docs/SWEEPS.md.")
    o.add_argument("file", help="sweep file (YAML)")
    o.add_argument("--out", "-o", required=True, metavar="RESULT.parquet", help="the result file")
    o.add_argument("--trials", type=whole_number, metavar="N",
                   help="trials (default: optimise.trials, else 50)")
    o.add_argument("--seed", type=whole_number, metavar="S",
                   help="the sampler's seed (default: optimise.seed, else 0)")
    o.add_argument("--resume", action="store_true",
                   help="complete an interrupted study (or extend a finished one to more "
                        "--trials): the same seed asks the same trials again, those already "
                        "done are taken from their rows, only the others run")
    o.add_argument("--overwrite", action="store_true", help="replace an existing result")
    _add_cluster_options(o)
    o.set_defaults(func=_in_memory(_cmd_optimise))
    so = ssub.add_parser(
        "sobol", help="Sobol sensitivity indices (SALib) of a sweep file's range axes",
        description="First-order and total Sobol indices (SALib, Saltelli's scheme) of each range "
                    "axis of a sweep file, for the file's aggregate over the conditions of each "
                    "metric, with 95 % confidence intervals; the designs run on the sweep's Dask "
                    "cluster. Writes DIR/sobol.csv, sobol.png and cases.parquet (a sweep result). "
                    "docs/SWEEPS.md.")
    so.add_argument("file", help="sweep file (YAML)")
    so.add_argument("--out", "-o", required=True, metavar="DIR",
                    help="folder for the files (created)")
    so.add_argument("--samples", type=whole_number, metavar="N",
                    help="base samples, a power of 2: N x (axes + 2) designs (default: the file's "
                         "samples: with sampling sobol, else 64)")
    so.add_argument("--seed", type=whole_number, default=0, metavar="S",
                    help="seed of the scrambled sequence and of the bootstrap (default 0)")
    so.add_argument("--overwrite", action="store_true",
                    help="replace the files of an earlier run in DIR")
    _add_cluster_options(so)
    so.set_defaults(func=_in_memory(_cmd_sobol))
    x = ssub.add_parser(
        "export", help="a sweep result as an xarray Dataset in a netCDF file",
        description="A sweep result (sweep run, optimise, or sobol's cases.parquet) as an xarray "
                    "Dataset: the design axes (a full grid) or a design index, the conditions "
                    "and the realisations as dimensions, the metrics as variables, each design's "
                    "aggregate as aggregate.<metric>; written as netCDF (netCDF4, h5netcdf or "
                    "scipy's netCDF-3, the first installed). docs/SWEEPS.md.")
    x.add_argument("result", metavar="RESULT", help="a sweep result (.parquet)")
    x.add_argument("--out", "-o", required=True, metavar="X.nc", help="the netCDF file")
    x.add_argument("--overwrite", action="store_true", help="replace an existing file")
    x.set_defaults(func=_in_memory(_cmd_export))
