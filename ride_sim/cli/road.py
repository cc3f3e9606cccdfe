"""``ride-sim road export`` and ``ride-sim road show``: road profiles under the tyre contacts of a model.

Each command stores its handler in ``func`` (``args.func(args)`` returns the exit code). Errors
are raised as ConfigError; the shell prints them as one line and exits 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ride_road.build import load_road
from ride_road.export import MIN_PSD_SAMPLES, check_psd_samples, export_csv, plot_road, sample_times
from ride_road.profile import RoadProfile

from ..contact import Contact
from ..errors import ConfigError
from ..model import load_model
from ..paths import output_file


def add_road_commands(subparsers) -> argparse.ArgumentParser:
    """Add ``road export`` and ``road show`` to an argparse subparsers object."""
    road = subparsers.add_parser(
        "road", help="export or plot road profiles",
        description="Road profiles under the tyre contacts of a vehicle model.")
    commands = road.add_subparsers(dest="road_command", metavar="{export,show}", required=True)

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
    parser.add_argument("road", metavar="R", help="shipped road name (see config/roads/) or path to a road .yaml")
    parser.add_argument("--model", required=True, metavar="M",
                        help="vehicle model (shipped name or .yaml path) whose tyre contacts are sampled")
    parser.add_argument("--duration", required=True, type=float, metavar="S", help="duration in s")
    parser.add_argument("--rate", required=True, type=float, metavar="HZ", help="sample rate in Hz")
    parser.add_argument("--seed", type=int, metavar="N", help="seed of a random road (overrides its description)")
    parser.add_argument("--speed", type=float, metavar="V", help="constant speed in m/s (overrides the description)")


def model_contacts(model: str) -> list[Contact]:
    """The tyre contacts of a vehicle model, from ride_sim.model.load_model(model).contacts."""
    contacts = list(load_model(model).contacts)
    if not contacts:
        raise ConfigError(f"model '{model}' has no tyre contacts", source="argument", key="--model")
    return contacts


def _prepare(args) -> tuple[RoadProfile, list[Contact], np.ndarray]:
    road = load_road(args.road, seed=args.seed, speed_m_s=args.speed)
    contacts = model_contacts(args.model)
    return road, contacts, sample_times(args.duration, args.rate)


def _output(path: str, suffix: str, overwrite: bool = False) -> Path:
    """The --out file, checked before any work (ride_sim.paths: existing folder, writable, not
    replaced without --overwrite)."""
    return output_file(path, option="--out", overwrite=overwrite, suffixes=(suffix,))


def run_export(args) -> int:
    """``road export``: CSV of t and the elevation under each contact."""
    out = _output(args.out, ".csv", getattr(args, "overwrite", False))
    road, contacts, t = _prepare(args)
    export_csv(road, contacts, t, out)
    print(f"wrote {out}: {t.size} samples x {len(contacts)} contacts ({road.description})")
    return 0


def run_show(args) -> int:
    """``road show``: plot of the profile per contact and its spatial PSD."""
    out = _output(args.out, ".png", getattr(args, "overwrite", False))
    sample_times(args.duration, args.rate)  # each a number > 0, then enough of them
    check_psd_samples(args.duration, args.rate)
    road, contacts, t = _prepare(args)
    plot_road(road, contacts, t, out)
    print(f"wrote {out} ({road.description})")
    return 0
