"""``ride-sim``: one command line with subcommands for every part of ride_sim.

Errors a user can make (a bad file, key, value or argument) print one line
``ride-sim: error: ...`` and exit with code 2; nothing prints a traceback for them. Output paths
are checked before any work (:mod:`ride_sim.paths`), and so are the steps, memory and disk a run
needs (:mod:`ride_sim.limits`; ``--allow-large`` lifts the budget, never what the machine has).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys
from typing import Any, Callable, Sequence

import numpy as np

from . import __version__, console
from .errors import EXIT_USAGE, ConfigError, one_line

# what matplotlib writes by suffix (``model info --plot``)
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors as one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        console.error(f"{self.prog}: {message}")
        raise SystemExit(EXIT_USAGE)


def parse_overrides(pairs: Sequence[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (VALUE read as YAML: numbers, booleans, strings) to a dict."""
    from .config import safe_load_text

    result: dict[str, Any] = {}
    for pair in pairs or ():
        if "=" not in pair:
            raise ConfigError(f"expected KEY=VALUE, got '{pair}'", source="argument", key="--set")
        key, value = pair.split("=", 1)
        if not key.strip():
            raise ConfigError(f"empty KEY in '{pair}'", source="argument", key="--set")
        result[key.strip()] = safe_load_text(value, f"argument: --set {key.strip()}")
    return result


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got '{text}'")
    return value


def add_model_argument(parser: argparse.ArgumentParser, required: bool = True, default: str | None = None) -> None:
    parser.add_argument("--model", "-m", required=required and default is None, default=default,
                        help="shipped model name (see `ride-sim model list`) or path to a model YAML")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", dest="model_set",
                        help="override a model value by dotted key, e.g. parameters.seat_x_m=-0.4 "
                             "or links.seat.stiffness_n_m=20000 (repeatable)")


# ----------------------------------------------------------------------------------------------
# model


def _cmd_model_list(args: argparse.Namespace) -> int:
    from .model import load_model, shipped_models

    for name in shipped_models():
        model = load_model(name)
        print(f"{name:30s} {model.n_dof:2d} DOF  {model.description}")
    return 0


def _cmd_model_info(args: argparse.Namespace) -> int:
    from . import inspection
    from .model import load_model, output_names_doc

    model = load_model(args.model, parse_overrides(args.model_set))
    print(inspection.describe(model))
    if args.outputs:
        print("  inputs: " + ", ".join(model.input_names))
        print("  outputs (" + output_names_doc() + "):")
        for name in model.output_names:
            print(f"    {name}")
    if args.sensors:
        from .runconfig import default_sensors

        print("  default sensors (/ride_sim/sensors; the run's `sensors` parameter adds more): "
              + ", ".join(default_sensors(model)))
        print("  actuators (/ride_sim/actuator/commands, effort = force in N): "
              + ", ".join(a.name for a in model.actuators))
    if args.plot:
        from .paths import output_file, write_error

        if not model.human_bodies():
            raise ConfigError(f"model '{model.name}' has no human: nothing to plot", key="--plot")
        path = output_file(args.plot, option="--plot", overwrite=args.overwrite, suffixes=PLOT_SUFFIXES)
        try:
            inspection.plot(model, str(path))
        except OSError as exc:
            raise write_error(path, exc) from None
        print(f"wrote {path}")
    return 0


def _add_model(sub: Any) -> None:
    p = sub.add_parser("model", help="list and inspect models", description="List and inspect vehicle + human models.")
    msub = p.add_subparsers(dest="model_command", required=True, parser_class=_Parser)
    pl = msub.add_parser("list", help="the shipped models", description="List the shipped models.")
    pl.set_defaults(func=_cmd_model_list)
    pi = msub.add_parser("info", help="DOFs, modes, static loads, rigid-seat human response",
                         description="Print the DOFs, natural frequencies and damping ratios, static tyre loads, "
                                     "and for a model with a human the seat-to-segment transmissibility and "
                                     "apparent-mass peaks on a rigid seat.")
    pi.add_argument("model", help="shipped model name or path")
    pi.add_argument("--set", action="append", metavar="KEY=VALUE", dest="model_set", help="override a model value")
    pi.add_argument("--outputs", action="store_true", help="also list every input and output name")
    pi.add_argument("--sensors", action="store_true",
                    help="also list the default sensor set and the actuators (what a controller sees and drives)")
    pi.add_argument("--plot", metavar="FILE.png", help="plot transmissibility and apparent mass on a rigid seat "
                                                      "(.png, .pdf, .svg, ...; in a folder that exists)")
    pi.add_argument("--overwrite", action="store_true", help="replace an existing --plot file")
    pi.set_defaults(func=_cmd_model_info)


# ----------------------------------------------------------------------------------------------
# simulate


def _rms(a: np.ndarray) -> float:
    """RMS, scaled by the peak first: huge finite values must not overflow in a * a."""
    peak = float(np.max(np.abs(a))) if a.size else 0.0
    if peak == 0.0 or not np.isfinite(peak):
        return peak
    return peak * float(np.sqrt(np.mean((a / peak) ** 2)))


def print_peaks(result: Any, model: Any, file: Any = sys.stdout) -> None:
    """Peak and RMS vertical acceleration of every body (m/s^2)."""
    print(f"{'body':24s} {'peak |a| m/s^2':>15s} {'RMS a m/s^2':>13s}", file=file)
    for body in model.bodies:
        a = result.output(f"{body.name}.z.acc")
        print(f"{body.label:24s} {np.max(np.abs(a)):15.4g} {_rms(a):13.4g}", file=file)
    for body in model.bodies:
        for coord in body.coordinates[1:]:
            a = result.output(f"{body.name}.{coord}.acc")
            print(f"{body.label + ' ' + coord + ' (rad/s^2)':24s} {np.max(np.abs(a)):15.4g} {_rms(a):13.4g}",
                  file=file)


def _spec_of(obj) -> object:
    """A road's or controller's ``spec``, a property or a method alike."""
    spec = getattr(obj, "spec", None)
    return spec() if callable(spec) else spec


def _cmd_simulate(args: argparse.Namespace) -> int:
    from . import limits
    from .engine import simulate
    from .model import load_model
    from .paths import output_file, write_error
    from .scenario import load_controller_for, load_road_for

    budget = limits.Budget(allow_large=args.allow_large)
    limits.check_steps(args.duration, args.rate, limits.Budget(allow_large=True))  # countable at all
    if args.actuator_delay < 0:  # 0 is checked for an algebraic loop once the controller exists
        raise ConfigError(f"must be >= 0 (got {args.actuator_delay})", key="actuator_delay_steps")
    out = None
    if args.out:  # the path first: a bad one is known before any work
        out = output_file(args.out, option="--out", overwrite=args.overwrite, suffixes=(".npz",))
    model = load_model(args.model, parse_overrides(args.model_set))
    steps = limits.check_simulate(args.duration, args.rate, n_inputs=len(model.input_names),
                                  n_outputs=len(model.output_names), n_contacts=len(model.contacts),
                                  n_actuators=len(model.actuators), delay_steps=args.actuator_delay, out=out,
                                  budget=budget)
    limits.check_delay_for_model(model, args.controller, args.actuator_delay, steps, budget)
    road = load_road_for(args.road, seed=args.seed, speed_m_s=args.speed)
    controller = load_controller_for(args.controller, model, args.rate, args.actuator_delay)
    from .stability import check_closed_loop

    from .engine import check_delay

    check_delay(model, controller, args.rate, args.actuator_delay)
    check_closed_loop(model, controller, args.rate, args.actuator_delay)
    result = simulate(model, road, controller, duration_s=args.duration, rate_hz=args.rate,
                      actuator_delay_steps=args.actuator_delay, tyre_lift_off=args.tyre_lift_off,
                      bump_stops=args.bump_stops,
                      meta={"road_spec": getattr(road, "spec", None), "controller_spec": _spec_of(controller)})
    print(f"{model.name} on {getattr(road, 'description', args.road)}, controller {args.controller}, "
          f"{args.duration:g} s at {args.rate:g} Hz")
    bad = result.first_non_finite()
    if bad is not None:
        t_s, name = bad
        console.error(f"simulate: the run's values are not finite from t = {t_s:g} s (first: {name}): the loop "
                      f"diverged or an input is out of range{'; nothing written' if out is not None else ''}")
        return 1
    print_peaks(result, model)
    if result.meta.get("limited_samples"):
        print(f"actuator force or rate limit reached in {result.meta['limited_samples']} samples")
    if out is not None:
        try:
            path = result.save_npz(out)
        except OSError as exc:
            raise write_error(out, exc) from None
        print(f"wrote {path} ({len(result.input_names)} inputs, {len(result.output_names)} outputs, {result.t_s.size} samples)")
    return 0


def add_run_arguments(p: argparse.ArgumentParser, *, default_duration: float = 5.0) -> None:
    add_model_argument(p)
    p.add_argument("--road", "-r", required=True, help="shipped road name (e.g. seed_sine_bump, iso8608_C) or path")
    p.add_argument("--controller", "-c", default="passive", help="shipped controller name (passive, pid_seed, "
                                                                    "pid_tuned, skyhook, lqr) or path (default passive); "
                                                                    "run also takes external: no ride_sim controller, "
                                                                    "yours attaches (docs/CONTROLLER_INTERFACE.md)")
    p.add_argument("--duration", type=positive_float, default=default_duration, help="simulated time, s")
    p.add_argument("--rate", type=positive_float, default=1000.0, help="loop rate, Hz (default 1000)")
    p.add_argument("--seed", type=int, default=None, help="random road realisation (overrides the road's seed)")
    p.add_argument("--speed", type=positive_float, default=None, help="vehicle speed, m/s (overrides the road's)")
    p.add_argument("--actuator-delay", type=int, default=1, metavar="STEPS",
                   help="samples between a measurement and the step its command acts in (default 1; `run` needs >= 1, "
                        "`simulate` also takes 0 where the loop has no algebraic loop)")
    p.add_argument("--tyre-lift-off", action="store_true", help="tyres cannot pull on the road (nonlinear)")
    p.add_argument("--bump-stops", action="store_true", help="engage the links' bump stops (nonlinear)")
    p.add_argument("--allow-large", action="store_true",
                   help="lift the budget checked before the run starts (10 million steps, 2 GB of memory for "
                        "simulate, a 10 GB bag for run, a closed loop of 1,000 states for the actuator delay); "
                        "the memory and disk the machine has are always checked")


def _add_simulate(sub: Any) -> None:
    p = sub.add_parser("simulate", help="offline run (no ROS) to an .npz file",
                       description="Run the closed (or open) loop offline, print peak and RMS acceleration per "
                                   "body, and optionally write every named input and output to an .npz file "
                                   "(array `t` plus one array per name; see README 'Signal names').")
    add_run_arguments(p)
    p.add_argument("--out", "-o", metavar="FILE.npz", help="write the run to this .npz file (in a folder "
                                                           "that exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=_cmd_simulate)


# ----------------------------------------------------------------------------------------------
# assembling the command line


# Subcommand groups that live with their own package: (module, function adding them).
_EXTERNAL: list[tuple[str, str]] = [
    ("ride_road.cli", "add_road_commands"),
    ("ride_controller.tuning", "add_tune_commands"),
    ("ride_sim.cosim", "add_cosim_commands"),
    ("ride_sim.report", "add_analysis_commands"),
    ("ride_sim.bag_cli", "add_bag_commands"),
    ("ride_sim.sweep.cli", "add_sweep_commands"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ride-sim", description="Vehicle ride-comfort co-simulation: quarter, half and full car "
                                                  "with seated humans, roads, controllers, ROS 2 runs, bags, ISO 2631-1.")
    parser.add_argument("--version", action="version", version=f"ride-sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    _add_model(sub)
    _add_simulate(sub)
    for module_name, function_name in _EXTERNAL:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # that part is not there (yet)
            raise
        getattr(module, function_name)(sub)
    return parser


# OSErrors about a path the user gave (exit 2 like any bad argument); others (a full disk, an
# I/O error) exit 1. Both are one line naming the path.
_PATH_ERRNOS = {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.EACCES, errno.EPERM, errno.EROFS,
                errno.ENAMETOOLONG, errno.ELOOP}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return int(func(args) or 0)
    except ConfigError as exc:
        console.error(one_line(exc))
        return EXIT_USAGE
    except KeyboardInterrupt:
        console.fresh_line()
        sys.stderr.write("ride-sim: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # not checked up front (a race, a full disk): still one line naming the path
        where = f"{exc.filename}: " if exc.filename else ""
        console.error(f"{where}{exc.strerror or exc}")
        return EXIT_USAGE if exc.errno in _PATH_ERRNOS else 1
    except MemoryError:
        console.error("out of memory (see --allow-large in --help: the limits checked before a run)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
