"""``ride-sim model list | info``: the shipped models and what one is made of."""

from __future__ import annotations

import argparse
from typing import Any

from ride_sim.core.config import parse_overrides
from ride_sim.core.errors import ConfigError
from ride_sim.cli.common import PLOT_SUFFIXES, Parser


def _cmd_model_list(args: argparse.Namespace) -> int:
    # read from the files, not assembled: the list answers at once (ride_sim.core.model_spec)
    from ride_sim.core.config import shipped_names
    from ride_sim.core.model_spec import summarise

    for name in shipped_names("models"):
        summary = summarise(name)
        print(f"{name:30s} {summary.n_dof:2d} DOF  {summary.description}")
    return 0


def _cmd_model_info(args: argparse.Namespace) -> int:
    from ride_sim.cli import inspection
    from ride_sim.core.model import load_model, output_names_doc

    model = load_model(args.model, parse_overrides(args.model_set))
    print(inspection.describe(model))
    if args.outputs:
        print("  inputs: " + ", ".join(model.input_names))
        print("  outputs (" + output_names_doc() + "):")
        for name in model.output_names:
            print(f"    {name}")
    if args.sensors:
        from ride_sim.core.runconfig import default_sensors

        print("  default sensors (/ride_sim/sensors; the run's `sensors` parameter adds more): "
              + ", ".join(default_sensors(model)))
        print("  actuators (/ride_sim/actuator/commands, effort = force in N): "
              + ", ".join(a.name for a in model.actuators))
    if args.plot:
        from ride_sim.cli.paths import output_file, write_error

        if not model.human_bodies():
            raise ConfigError(f"model '{model.name}' has no human: nothing to plot", key="--plot")
        path = output_file(args.plot, option="--plot", overwrite=args.overwrite, suffixes=PLOT_SUFFIXES)
        try:
            inspection.plot(model, str(path))
        except OSError as exc:
            raise write_error(path, exc) from None
        print(f"wrote {path}")
    return 0


def add_model_commands(sub: Any) -> None:
    p = sub.add_parser("model", help="list and inspect models", description="List and inspect vehicle + human models.")
    msub = p.add_subparsers(dest="model_command", required=True, parser_class=Parser)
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
