"""``ride-sim simulate``: an offline run (no ROS), its peaks and RMS, optionally to an .npz file."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from ride_sim.core import console
from ride_sim.core.config import parse_overrides
from ride_sim.core.errors import ConfigError
from ride_sim.cli.common import add_run_arguments

if TYPE_CHECKING:
    import numpy as np


def _rms(a: np.ndarray) -> float:
    """RMS, scaled by the peak first: huge finite values must not overflow in a * a."""
    import numpy as np

    peak = float(np.max(np.abs(a))) if a.size else 0.0
    if peak == 0.0 or not np.isfinite(peak):
        return peak
    return peak * float(np.sqrt(np.mean((a / peak) ** 2)))


def print_peaks(result: Any, model: Any, file: Any = sys.stdout) -> None:
    """Peak and RMS vertical acceleration of every body (m/s^2)."""
    import numpy as np

    rows = [(body.label, f"{body.name}.z.acc") for body in model.bodies]
    rows += [(f"{body.label} {coord} (rad/s^2)", f"{body.name}.{coord}.acc") for body in model.bodies
             for coord in body.coordinates[1:]]
    width = max([24] + [len(label) for label, _ in rows])
    print(f"{'body':{width}s} {'peak |a| m/s^2':>15s} {'RMS a m/s^2':>13s}", file=file)
    for label, name in rows:
        a = result.output(name)
        print(f"{label:{width}s} {np.max(np.abs(a)):15.4g} {_rms(a):13.4g}", file=file)


def comfort_segments(result: Any, model: Any, rate_hz: float) -> list[dict]:
    """The ISO 2631-1 a_w and Annex C comfort class of every body segment of an offline run, by
    ride_sim.analysis.metrics.segment_report with the weightings of ``ride-sim analyse`` (Wk
    vertical, We rotational): rows for :func:`ride_sim.cli.run.comfort_lines`."""
    from ride_sim.analysis.metrics import segment_report
    from ride_sim.analysis.report_run import weighting_for

    rows = [(f"{body.name}.{coord}", body.label if coord == "z" else f"{body.label} {coord}", coord)
            for body in model.bodies for coord in body.coordinates]
    report = segment_report({key: result.output(f"{key}.acc") for key, _, _ in rows}, rate_hz,
                            weighting={key: weighting_for(coord) for key, _, coord in rows})
    return [{"label": label, "weighting": report[key]["weighting"], "a_w": report[key]["weighted_rms_m_s2"],
             "unit": "m/s^2" if coord == "z" else "rad/s^2",
             "comfort": report[key]["comfort"] if coord == "z" else None} for key, label, coord in rows]


def _spec_of(obj) -> object:
    """A road's or controller's ``spec``, a property or a method alike."""
    spec = getattr(obj, "spec", None)
    return spec() if callable(spec) else spec


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ride_sim.app import limits
    from ride_sim.core.engine import simulate
    from ride_sim.core.model import load_model
    from ride_sim.cli.paths import output_file, write_error
    from ride_controller import controller_named
    from ride_road import load_road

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
    road = load_road(args.road, seed=args.seed, speed_m_s=args.speed)
    controller = controller_named(args.controller, model, args.rate, args.actuator_delay)
    from ride_sim.core.engine import check_delay
    from ride_sim.core.stability import check_closed_loop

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
    from ride_sim.cli.run import comfort_lines

    print("\n".join(line[2:] for line in comfort_lines(comfort_segments(result, model, args.rate))))
    from ride_sim.analysis.validity import print_simulated  # a linear tyre in tension: a validity warning

    print_simulated(result, model, tyre_lift_off=args.tyre_lift_off)
    if result.meta.get("limited_samples"):
        print(f"actuator force or rate limit reached in {result.meta['limited_samples']} samples")
    if out is not None:
        try:
            path = result.save_npz(out)
        except OSError as exc:
            raise write_error(out, exc) from None
        print(f"wrote {path} ({len(result.input_names)} inputs, {len(result.output_names)} outputs, {result.t_s.size} samples)")
    return 0


def add_simulate_commands(sub: Any) -> None:
    p = sub.add_parser("simulate", help="offline run (no ROS) to an .npz file",
                       description="Run the closed (or open) loop offline, print peak and RMS acceleration per "
                                   "body and each body segment's ISO 2631-1 weighted a_w and comfort class, and "
                                   "optionally write every named input and output to an .npz file "
                                   "(array `t` plus one array per name; see README 'Signal names').")
    add_run_arguments(p)
    p.add_argument("--out", "-o", metavar="FILE.npz", help="write the run to this .npz file (in a folder "
                                                           "that exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=_cmd_simulate)
