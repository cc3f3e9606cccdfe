"""``ride-sim road list``, ``road export`` and ``road show``: the shipped roads, and road profiles under
the tyre contacts of a model.

Each command stores its handler in ``func`` (``args.func(args)`` returns the exit code). Errors
are raised as ConfigError; the shell prints them as one line and exits 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ride_sim.core.errors import ConfigError
from ride_sim.cli.common import names_help, number, shipped, whole_number

if TYPE_CHECKING:  # the commands import them when they run: `ride-sim --help` loads none of them
    import numpy as np

    from ride_road.profile import RoadProfile

    from ride_sim.core.contact import Contact

# ride_road.export.MIN_PSD_SAMPLES, for the help text (test_road checks that they agree)
MIN_PSD_SAMPLES = 256


def add_road_commands(subparsers) -> argparse.ArgumentParser:
    """Add ``road list``, ``road export`` and ``road show`` to an argparse subparsers object."""
    road = subparsers.add_parser(
        "road", help="list, export or plot road profiles",
        description="The shipped roads, and road profiles under the tyre contacts of a vehicle model.")
    commands = road.add_subparsers(dest="road_command", metavar="{list,export,show}", required=True)

    listing = commands.add_parser("list", help="the shipped roads, one line each",
                                  description="List the shipped roads (config/roads/) with what each is.")
    listing.set_defaults(func=run_list)

    export = commands.add_parser(
        "export", help="write the road elevation at each contact of a model to CSV",
        description="Sample road R at the tyre contacts of model M and write a CSV with a header "
                    "row 't,<contact>,...': time in s, then the elevation in m (up positive) under "
                    "each contact.")
    _common_arguments(export)
    export.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write (in a folder that exists)")
    export.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    export.set_defaults(func=run_export)

    show = commands.add_parser(
        "show", help="plot the profile at each contact and its PSD against the ISO 8608 classes",
        description="Plot the elevation under each contact of model M over time and its "
                    "displacement PSD in spatial frequency (Welch, one-sided, m^3) on log-log axes "
                    "with the ISO 8608 class limits and the class geometric-mean line. The PSD needs at least "
                    f"{MIN_PSD_SAMPLES} samples (duration x rate).")
    _common_arguments(show)
    show.add_argument("--out", required=True, metavar="FILE.png", help="image file to write (PNG, in a folder that "
                                                                      "exists)")
    show.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    show.set_defaults(func=run_show)
    return road


def _common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("road", metavar="R", help=f"shipped road ({names_help('roads')}; `ride-sim road list`) or "
                                                  "path to a road .yaml")
    parser.add_argument("--model", required=True, metavar="M",
                        help=f"vehicle model whose tyre contacts are sampled: shipped ({names_help('models')}) or "
                             ".yaml path")
    # malformed text is refused by argparse; the values' ranges by ride_road (ConfigError naming the option)
    parser.add_argument("--duration", required=True, type=number("in s", "5 or 0.5", positive=False), metavar="S",
                        help="duration in s")
    parser.add_argument("--rate", required=True, type=number("in Hz", "1000 or 2.5e3", positive=False), metavar="HZ",
                        help="sample rate in Hz")
    parser.add_argument("--seed", type=whole_number, metavar="N",
                        help="seed of a random road (overrides its description)")
    parser.add_argument("--speed", type=number("in m/s", "20 or 13.9", positive=False), metavar="V",
                        help="constant speed in m/s (overrides the description)")


def run_list(args) -> int:
    """``road list``: every shipped road and the description its builder gives."""
    from ride_road.build import load_road

    names = shipped("roads")
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:{width}s}  {load_road(name).description}")
    return 0


def load_model(name: str):
    """ride_sim.core.model.load_model, imported when a command needs it (tests replace this name)."""
    from ride_sim.core.model import load_model as load

    return load(name)


def model_contacts(model: str) -> list[Contact]:
    """The tyre contacts of a vehicle model, from ride_sim.core.model.load_model(model).contacts."""
    contacts = list(load_model(model).contacts)
    if not contacts:
        raise ConfigError(f"model '{model}' has no tyre contacts", source="argument", key="--model")
    return contacts


def _prepare(args) -> tuple[RoadProfile, list[Contact], np.ndarray]:
    from ride_road.build import load_road
    from ride_road.export import sample_times

    road = load_road(args.road, seed=args.seed, speed_m_s=args.speed)
    contacts = model_contacts(args.model)
    return road, contacts, sample_times(args.duration, args.rate)


def _output(path: str, suffix: str, overwrite: bool = False) -> Path:
    """The --out file, checked before any work (ride_sim.cli.paths: existing folder, writable, not
    replaced without --overwrite)."""
    from ride_sim.cli.paths import output_file

    return output_file(path, option="--out", overwrite=overwrite, suffixes=(suffix,))


def run_export(args) -> int:
    """``road export``: CSV of t and the elevation under each contact."""
    from ride_road.export import export_csv

    out = _output(args.out, ".csv", getattr(args, "overwrite", False))
    road, contacts, t = _prepare(args)
    export_csv(road, contacts, t, out)
    print(f"wrote {out}: {t.size} samples x {len(contacts)} contacts ({road.description})")
    return 0


def run_show(args) -> int:
    """``road show``: plot of the profile per contact and its spatial PSD."""
    from ride_road.export import check_psd_samples, plot_road, sample_times

    out = _output(args.out, ".png", getattr(args, "overwrite", False))
    sample_times(args.duration, args.rate)  # each a number > 0, then enough of them
    check_psd_samples(args.duration, args.rate)
    road, contacts, t = _prepare(args)
    plot_road(road, contacts, t, out)
    print(f"wrote {out} ({road.description})")
    return 0
