"""``ride-sim tune zn | optimise | passive``: Ziegler-Nichols, and ride-comfort tuning of PID gains or
passive parameters, with the result optionally written as a controller (or overrides) file."""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

from ride_sim.core import config as cfg
from ride_sim.core.config import parse_overrides
from ride_sim.core.errors import ConfigError
from ride_sim.cli.common import check_cluster_options, hertz, metres_per_second, names_help, positive_float, seconds, whole_number

if TYPE_CHECKING:  # the commands import them when they run (ride_controller loads scipy): `--help` needs none
    from ride_controller.optimise import Scenario
    from ride_controller.pid import PIDController

    from ride_sim.core.model import Model


def _limit(text: str) -> float | None:
    if text.lower() in ("none", "off"):
        return None
    return positive_float(text)


def _tuned_model(args: argparse.Namespace) -> Model:
    """The model of ``--model`` and ``--set``, with the actuator delay checked for it."""
    from ride_sim.app.limits import Budget, check_delay_for_model
    from ride_sim.core.model import load_model

    model = load_model(args.model, parse_overrides(args.model_set) or None)
    if args.actuator_delay < 1:
        raise ConfigError("must be >= 1", source="argument", key="--actuator-delay")
    # the loops tuned are built with the delay: refuse one too large before building any
    check_delay_for_model(model, "pid", args.actuator_delay, math.inf, Budget(allow_large=args.allow_large))
    return model


def _base_pid(args: argparse.Namespace, model: Model) -> PIDController:
    from ride_controller.loader import build_controller
    from ride_controller.pid import PIDController

    if getattr(args, "measure", None) or getattr(args, "actuator", None):
        if not (args.measure and args.actuator):
            raise ConfigError("--measure and --actuator go together", source="argument", key="--measure")
        spec = {"type": "pid", "loops": {"loop": {"measure": args.measure, "gains": {"p": 1.0},
                                                  "actuators": args.actuator}}}
        return build_controller(spec, model, args.rate, source="argument", check_stability=False)
    data, path = cfg.load("controllers", args.base)
    ctl = build_controller(data, model, args.rate, source=str(path), check_stability=False)
    if not isinstance(ctl, PIDController):
        raise ConfigError(f"the base controller must be a PID (got {type(ctl).__name__})", source=str(path), key="type")
    return ctl


def _common_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", "-m", required=True, help=f"shipped model ({names_help('models')}) or path to a "
                                                        "model YAML")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", dest="model_set",
                   help="override a model value by dotted key (repeatable)")
    p.add_argument("--rate", type=hertz, default=1000.0, help="loop rate, Hz (default 1000)")
    p.add_argument("--actuator-delay", type=whole_number, default=1, metavar="STEPS",
                   help="samples between a measurement and the step its command acts in (>= 1, default 1)")
    p.add_argument("--allow-large", action="store_true",
                   help="lift the budget on the closed loop's size (1,000 states with the actuator delay)")


def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--road", "-r", default="iso8608_C", help=f"shipped road ({names_help('roads')}) or path "
                                                            "(default iso8608_C)")
    p.add_argument("--realisations", type=whole_number, default=4, help="road realisations (default 4)")
    p.add_argument("--seed", type=whole_number, default=0, help="seed of the first realisation (default 0; then +1, +2 ...)")
    p.add_argument("--duration", type=seconds, default=10.0, help="seconds per realisation (default 10)")
    p.add_argument("--speed", type=metres_per_second, default=None, help="vehicle speed, m/s (default: the road's)")
    p.add_argument("--fade-in", type=float, default=20.0, metavar="M",
                   help="fade-in of a random road, m (default 20: no kick at t = 0); 0 = none")
    p.add_argument("--target", default="head", help="body (head, seat, ...) or output whose Wk a_w is minimised "
                                                    "(default head)")
    p.add_argument("--max-travel-peak", type=_limit, default=0.08, metavar="M",
                   help="peak suspension travel limit, m (default 0.08: the bump-stop clearance; 'none' = off)")
    p.add_argument("--max-travel-rms", type=_limit, default=0.08 / 3, metavar="M",
                   help="RMS suspension travel limit, m (default 0.0267 = 0.08/3; 'none' = off)")
    p.add_argument("--max-tyre-load-rms", type=_limit, default=1.0 / 3, metavar="RATIO",
                   help="RMS dynamic tyre load / static load limit (default 1/3; 'none' = off)")
    p.add_argument("--max-force", type=_limit, default=None, metavar="N",
                   help="peak actuator force limit, N (default: the actuators' force limit)")
    p.add_argument("--max-seat-travel", type=_limit, default=None, metavar="M",
                   help="peak dynamic seat travel limit, m (default: none for optimise, 0.05 for passive)")
    p.add_argument("--max-evaluations", type=whole_number, default=400, help="budget of candidate evaluations (>= 1, default "
                                                                    "400)")
    p.add_argument("--no-verify", action="store_true", help="skip the engine.simulate check of the result")
    p.add_argument("--held-out", type=whole_number, default=8, metavar="N",
                   help="check the constraints on N more realisations, seeds after the tuning set, each on its own "
                        "(default 8; 0 = none)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="evaluate the candidates on an existing Dask cluster (its workers sample the roads); "
                        "same result as in process")
    p.add_argument("--workers", type=whole_number, metavar="N",
                   help="evaluate the candidates on a local Dask cluster of N worker processes "
                        "(default: neither, in this process one after the other)")


def _scenario_keywords(args: argparse.Namespace, model: Model) -> dict[str, Any]:
    """The make_scenario keywords of the tuning set (checked; the road by name, so a worker can sample it)."""
    from ride_controller.optimise import Limits

    from ride_sim.app import limits as budget_limits

    if args.realisations < 1:
        raise ConfigError("must be >= 1", source="argument", key="--realisations")
    if args.actuator_delay < 1:
        raise ConfigError("must be >= 1", source="argument", key="--actuator-delay")
    if not (math.isfinite(args.fade_in) and args.fade_in >= 0):
        raise ConfigError(f"must be >= 0, got {args.fade_in:g}", source="argument", key="--fade-in")
    # the road realisations are sampled up front and simulated at once: their memory first
    steps = budget_limits.check_steps(args.duration, args.rate, budget_limits.Budget(allow_large=True))
    per_step = 8.0 * (6 * len(model.contacts) + 2 * len(model.output_names) + 8)
    budget_limits.check_memory(args.realisations * steps * per_step, budget_limits.Budget(allow_large=args.allow_large),
                               key=f"--duration {args.duration:g} s x --realisations {args.realisations} at "
                                   f"--rate {args.rate:g} Hz",
                               what=f"the tuning scenario ({args.realisations * steps:,.0f} samples)")
    limits = Limits(args.max_travel_peak, args.max_travel_rms, args.max_tyre_load_rms, args.max_force,
                    seat_travel_peak_m=args.max_seat_travel)
    return dict(road=args.road, rate_hz=args.rate, duration_s=args.duration, n_realisations=args.realisations,
                seed=args.seed, target=args.target, limits=limits, actuator_delay_steps=args.actuator_delay,
                fade_in_m=args.fade_in or None, speed_m_s=args.speed)


@contextlib.contextmanager
def _candidate_evaluator(args: argparse.Namespace, scheduler: str | None, make_job: Callable[[], Any]) -> Iterator[Any]:
    """None (in process) without --scheduler / --workers, else a cluster evaluator of ``make_job()``
    (``scheduler``: the checked --scheduler)."""
    if scheduler is None and args.workers is None:
        yield None
        return
    from ride_sim.sweep.tuning import cluster_evaluator

    with cluster_evaluator(make_job(), scheduler=scheduler, n_workers=args.workers) as (evaluator, where):
        if not args.quiet:
            print(f"  ... candidates evaluated on {where}", file=sys.stderr)
        yield evaluator


def _held_out_from_args(args: argparse.Namespace, model: Model, scenario: Scenario) -> Scenario | None:
    from ride_controller.optimise import make_scenario

    n = getattr(args, "held_out", 0)
    if n < 0:
        raise ConfigError("must be >= 0", source="argument", key="--held-out")
    if not n:
        return None
    return make_scenario(model, road=args.road, rate_hz=args.rate, duration_s=args.duration, n_realisations=n,
                         seed=args.seed + args.realisations, target=args.target, limits=scenario.limits,
                         actuator_delay_steps=args.actuator_delay, fade_in_m=args.fade_in or None,
                         speed_m_s=args.speed)


def _cmd_zn(args: argparse.Namespace) -> int:
    from ride_controller.ziegler_nichols import ziegler_nichols

    if not args.k_min < args.k_max:
        raise ConfigError(f"--k-min {args.k_min:g} must be less than --k-max {args.k_max:g}", source="argument",
                          key="--k-min")
    model = _tuned_model(args)
    base = _base_pid(args, model)
    res = ziegler_nichols(model, base, loop=args.loop, actuator_delay_steps=args.actuator_delay,
                          k_range=(args.k_min, args.k_max), sign=-1.0 if args.negative else 1.0)
    print("\n".join(res.lines()))
    return 0


def _progress(quiet: bool) -> Callable[[str], None] | None:
    return None if quiet else (lambda msg: print(f"  ... {msg}", file=sys.stderr))


def _command_line(args: argparse.Namespace) -> str:
    """The tune command that reproduces a result (the options that change it)."""
    parts = ["ride-sim tune", args.tune_command, "--model", str(args.model)]
    for k in ("base", "measure", "actuator", "road", "realisations", "seed", "duration", "speed", "fade_in", "target",
              "max_travel_peak", "max_travel_rms", "max_tyre_load_rms", "max_force", "max_seat_travel",
              "max_evaluations", "held_out", "rate",
              "actuator_delay"):
        v = getattr(args, k, None)
        if v is not None and v is not False:
            parts += [f"--{k.replace('_', '-')}", f"{v:g}" if isinstance(v, float) else str(v)]
    if getattr(args, "tie_loops", False):
        parts.append("--tie-loops")
    for pair in getattr(args, "model_set", None) or ():
        parts += ["--set", pair]
    return " ".join(parts)


def _write_target(args: argparse.Namespace, family: str | None = None) -> Path | None:
    """The --write file, checked before the (long) tuning: a .yaml in a folder that exists,
    writable; ``tune passive`` does not replace a file without --overwrite; ``tune optimise``
    adds its block to a file the tuner wrote and replaces an earlier block for the same model
    family only with --overwrite."""
    from ride_controller.controller_file import BLOCK_RE

    from ride_sim.cli.paths import output_file

    if not args.write:
        return None
    path = output_file(args.write, option="--write", overwrite=args.overwrite, suffixes=(".yaml", ".yml"),
                       replaceable=family is not None)
    if family is not None and path.exists():
        text = cfg.read_text_file(path, what="controller file")
        if "\nmodels:\n" not in text and not text.startswith("models:\n"):
            raise ConfigError("not a file written by the tuner (no 'models:' map); choose another path",
                              source=str(path))
        families = {m.group("family") for m in map(BLOCK_RE.match, text.split("models:\n", 1)[1].splitlines()) if m}
        if family in families and not args.overwrite:
            raise ConfigError(f"'{args.write}' holds tuned gains for '{family}' already (use --overwrite to replace "
                              f"them)", source="argument", key="--write")
    return path


def _cmd_optimise(args: argparse.Namespace) -> int:
    from ride_controller.controller_file import pid_yaml_block, result_comments, write_controller_block
    from ride_controller.loader import build_controller
    from ride_controller.optimise import check_evaluations, make_scenario, optimise_pid

    from ride_sim.cli.paths import write_error

    check_evaluations(args.max_evaluations)
    model = _tuned_model(args)
    write = _write_target(args, args.family or model.name)
    base = _base_pid(args, model)
    scheduler = check_cluster_options(args.scheduler, args.workers)  # before any work
    keywords = _scenario_keywords(args, model)
    scenario = make_scenario(model, **keywords)
    held_out = _held_out_from_args(args, model, scenario)

    def job() -> Any:
        from ride_sim.sweep.tuning import TuningJob

        return TuningJob("pid", model, keywords, base=base, name=args.name)

    with _candidate_evaluator(args, scheduler, job) as evaluator:
        res = optimise_pid(scenario, base, tie_loops=args.tie_loops, max_evaluations=args.max_evaluations,
                           verify=not args.no_verify, name=args.name, progress=_progress(args.quiet),
                           held_out=held_out, evaluate_candidates=evaluator, parallel_starts=evaluator is not None)
    print("\n".join(res.lines()))
    if write is not None:
        family = args.family or model.name
        comments = [f"command: {_command_line(args)}"]
        comments += result_comments(res, args.base if not args.measure else "--measure")
        block = pid_yaml_block(family, res.controller, comments)
        try:
            path = write_controller_block(write, family, block, name=args.name,
                                          description="PID gains tuned for ride comfort (Wk head a_w) under limits")
        except OSError as exc:
            raise write_error(write, exc) from None
        # the written file must load back and be the same controller
        check = build_controller(cfg.load_yaml(path), model, args.rate, source=str(path),
                                 actuator_delay_steps=args.actuator_delay)
        print(f"wrote {path} ({family}); it loads back as: {check.describe()}")
    return 0


def _parse_params(pairs: Sequence[str] | None, model: Model) -> dict[str, tuple[float, float]] | None:
    from ride_controller.optimise import current_value

    if not pairs:
        return None
    out = {}
    for pair in pairs:
        m = re.fullmatch(r"\s*([^=]+?)\s*=\s*([^:]+):([^:]+)\s*", pair)
        if not m:
            raise ConfigError(f"expected KEY=LOW:HIGH, got '{pair}'", source="argument", key="--param")
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise ConfigError(f"LOW and HIGH must be numbers in '{pair}'", source="argument", key="--param") from None
        if not (0 < lo < hi):
            raise ConfigError(f"need 0 < LOW < HIGH in '{pair}'", source="argument", key="--param")
        current_value(model, m.group(1))
        out[m.group(1)] = (lo, hi)
    return out


def _cmd_passive(args: argparse.Namespace) -> int:
    import yaml
    from ride_controller.controller_file import result_comments
    from ride_controller.optimise import check_evaluations, make_scenario, optimise_passive, passive_problem

    from ride_sim.cli.paths import write_error
    from ride_sim.core.files import write_text_atomic

    check_evaluations(args.max_evaluations)
    model = _tuned_model(args)
    write = _write_target(args)
    scheduler = check_cluster_options(args.scheduler, args.workers)  # before any work
    keywords = _scenario_keywords(args, model)
    scenario = make_scenario(model, **keywords)
    controller_spec = None
    if args.controller not in (None, "passive"):
        controller_spec, _ = cfg.load("controllers", args.controller)
    params = _parse_params(args.param, model)
    overrides = parse_overrides(args.model_set)
    held_out = _held_out_from_args(args, model, scenario)

    def job() -> Any:
        from ride_sim.sweep.tuning import TuningJob

        return TuningJob("passive", model, keywords, problem=passive_problem(
            args.model, parameters=params, base_overrides=overrides or None, controller_spec=controller_spec))

    with _candidate_evaluator(args, scheduler, job) as evaluator:
        res = optimise_passive(scenario, args.model, parameters=params, base_overrides=overrides or None,
                               controller_spec=controller_spec, max_evaluations=args.max_evaluations,
                               verify=not args.no_verify, progress=_progress(args.quiet),
                               held_out=held_out, evaluate_candidates=evaluator)
    print("\n".join(res.lines()))
    nominal = getattr(res, "nominal", {})
    for k, v in res.parameters.items():
        print(f"  {k}: {nominal.get(k, float('nan')):.6g} -> {v:.6g}")
    print("  use with: " + " ".join(f"--set {k}={v:.6g}" for k, v in res.parameters.items()))
    if write is not None:
        lines = [f"# Passive parameters tuned by `ride-sim tune passive` for {model.name}", *[f"# {c}" for c in
                 result_comments(res, args.controller or "passive")],
                 yaml.safe_dump({"model": args.model, "overrides": res.parameters}, sort_keys=False)]
        try:
            write_text_atomic(write, "\n".join(lines))
        except OSError as exc:
            raise write_error(write, exc) from None
        print(f"wrote {write}")
    return 0


def add_tune_commands(subparsers: Any) -> None:
    """Add ``tune zn | optimise | passive`` to an argparse subparsers object."""
    p = subparsers.add_parser("tune", help="tune controllers and passive parameters",
                              description="Ziegler-Nichols from the discrete closed loop's eigenvalues, and "
                                          "ride-comfort optimisation of PID gains or passive parameters.")
    sub = p.add_subparsers(dest="tune_command", required=True, parser_class=type(p))

    pz = sub.add_parser("zn", help="Ziegler-Nichols ultimate gain/period from closed-loop eigenvalues",
                        description="Ultimate gain Ku and period Tu of the discrete loop (plant ZOH at the loop "
                                    "rate, actuator delay, P-only control on the base controller's measurements), "
                                    "from the spectral radius of the closed loop, and the classic ZN P/PI/PID table.")
    _common_model_args(pz)
    pz.add_argument("--base", default="pid_seed", help=f"PID controller ({names_help('controllers')}; or a path) "
                                                       "whose loops (measurement, actuators) are used "
                                                       "(default pid_seed)")
    pz.add_argument("--loop", default=None, help="one loop of the base controller only (default: all loops, same P)")
    pz.add_argument("--measure", default=None, help="instead of --base: the measured output or expression")
    pz.add_argument("--actuator", default=None, help="instead of --base: the actuator driven")
    pz.add_argument("--k-min", type=positive_float, default=1e-3, help="smallest P gain scanned (default 1e-3)")
    pz.add_argument("--k-max", type=positive_float, default=1e9, help="largest P gain scanned (default 1e9)")
    pz.add_argument("--negative", action="store_true", help="scan negative P gains (positive feedback) instead")
    pz.set_defaults(func=_cmd_zn)

    po = sub.add_parser("optimise", aliases=["optimize"], help="tune PID gains for ride comfort under limits",
                        description="Minimise the Wk-weighted RMS acceleration of the target over ISO 8608 road "
                                    "realisations, subject to suspension-travel, tyre-load and actuator limits, "
                                    "with a batched linear closed-loop simulation; then check with engine.simulate.")
    _common_model_args(po)
    po.add_argument("--base", default="pid_seed", help=f"PID controller ({names_help('controllers')}; or a path) "
                                                       "whose loop structure is tuned (default pid_seed)")
    po.add_argument("--measure", default=None, help="instead of --base: the measured output or expression")
    po.add_argument("--actuator", default=None, help="instead of --base: the actuator driven")
    po.add_argument("--tie-loops", action="store_true", help="one set of gains for every loop")
    _scenario_args(po)
    po.add_argument("--write", metavar="FILE.yaml", help="write (or update) a controller file with the tuned gains "
                                                         "(in a folder that exists)")
    po.add_argument("--overwrite", action="store_true", help="replace the --write file's earlier gains for this "
                                                             "model family")
    po.add_argument("--family", default=None, help="models: key to write (default the model name)")
    po.add_argument("--name", default="pid_tuned", help="controller name in the written file (default pid_tuned)")
    po.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    po.set_defaults(func=_cmd_optimise)

    pp = sub.add_parser("passive", help="tune passive seat/suspension parameters for ride comfort",
                        description="Minimise the Wk-weighted RMS acceleration of the target by changing passive "
                                    "model parameters (default: seat stiffness and damping, suspension damping, "
                                    "0.2x-5x), under the same limits as `tune optimise`.")
    _common_model_args(pp)
    pp.add_argument("--param", action="append", metavar="KEY=LOW:HIGH",
                    help="a model value to tune and its range, e.g. links.seat.stiffness_n_m=5000:100000 (repeatable)")
    pp.add_argument("--controller", default="passive", help=f"controller kept in the loop ({names_help('controllers')}"
                                                            "; or a path; default passive)")
    _scenario_args(pp)
    pp.add_argument("--write", metavar="FILE.yaml", help="write the tuned overrides to a YAML file (in a folder that "
                                                         "exists)")
    pp.add_argument("--overwrite", action="store_true", help="replace an existing --write file")
    pp.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    pp.set_defaults(func=_cmd_passive, max_evaluations=300, max_seat_travel=0.05)
