"""``road export`` and ``road show``: the road commands of the ride-sim command line.

The CLI shell calls :func:`add_road_commands` with its argparse subparsers object; each command
stores its handler in ``func`` (``args.func(args)`` returns the exit code). Errors are raised as
ConfigError; the shell prints them as one line and exits 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ride_sim.errors import ConfigError

from .build import load_road
from .contacts import Contact
from .profile import RoadProfile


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
                    "with the ISO 8608 class limits and the class geometric-mean line.")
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
    try:
        from ride_sim.model import load_model
    except ImportError as exc:
        raise ConfigError(f"vehicle models are not available ({exc})", source="argument", key="--model") from None
    contacts = list(load_model(model).contacts)
    if not contacts:
        raise ConfigError(f"model '{model}' has no tyre contacts", source="argument", key="--model")
    return contacts


def sample_times(duration_s: float, rate_hz: float) -> np.ndarray:
    """0, 1/rate, ... up to and including duration (when it is a whole number of samples)."""
    for key, value in (("--duration", duration_s), ("--rate", rate_hz)):
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(f"must be a finite number > 0, got {value:g}", source="argument", key=key)
    count = math.floor(duration_s * rate_hz + 1e-9) + 1
    if count > 50_000_000:
        raise ConfigError(f"{count} samples is too many", source="argument", key="--rate")
    return np.arange(count) / rate_hz


def _prepare(args) -> tuple[RoadProfile, list[Contact], np.ndarray]:
    road = load_road(args.road, seed=args.seed, speed_m_s=args.speed)
    contacts = model_contacts(args.model)
    return road, contacts, sample_times(args.duration, args.rate)


def _output(path: str, suffix: str, overwrite: bool = False) -> Path:
    """The --out file, checked before any work (ride_sim.paths: existing folder, writable, not
    replaced without --overwrite)."""
    from ride_sim.paths import output_file

    return output_file(path, option="--out", overwrite=overwrite, suffixes=(suffix,))


def export_csv(road: RoadProfile, contacts: list[Contact], t_s: np.ndarray, out: Path) -> None:
    names = [c.name for c in contacts]
    if len(set(names)) != len(names) or "t" in names or any("," in n for n in names):
        raise ConfigError(f"contact names must be unique, without commas and not 't': {names}",
                          source="argument", key="--model")
    z, _ = road.sample(t_s, contacts)
    data = np.column_stack([t_s, z.T])
    try:
        np.savetxt(out, data, delimiter=",", header=",".join(["t", *names]), comments="", fmt="%.10g")
    except OSError as exc:
        raise ConfigError(f"cannot write ({exc.strerror})", source=str(out)) from None


def run_export(args) -> int:
    """``road export``: CSV of t and the elevation under each contact."""
    out = _output(args.out, ".csv", getattr(args, "overwrite", False))
    road, contacts, t = _prepare(args)
    export_csv(road, contacts, t, out)
    print(f"wrote {out}: {t.size} samples x {len(contacts)} contacts ({road.description})")
    return 0


def spatial_psd(distance_m: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided displacement PSD (m^3) of z over distance, in cycles/m (Welch, Hann, 50 %)."""
    from scipy.signal import welch

    span = distance_m[-1] - distance_m[0]
    if z.size < 16 or span <= 0:
        return np.empty(0), np.empty(0)
    dx = span / (z.size - 1)
    if not np.allclose(np.diff(distance_m), dx, rtol=1e-6, atol=1e-12):
        grid = distance_m[0] + np.arange(z.size) * dx      # variable speed: resample on even steps
        z = np.interp(grid, distance_m, z)
    nperseg = int(min(z.size, max(256, 2 ** int(math.log2(max(z.size // 8, 1))))))
    n, g = welch(z, fs=1.0 / dx, nperseg=nperseg)
    return n[1:], g[1:]


def plot_road(road: RoadProfile, contacts: list[Contact], t_s: np.ndarray, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import iso8608

    z, _ = road.sample(t_s, contacts)
    d = road.contact_distances(t_s, contacts)
    fig, (ax_t, ax_n) = plt.subplots(2, 1, figsize=(9, 9), constrained_layout=True)
    for i, c in enumerate(contacts):
        ax_t.plot(t_s, z[i] * 1e3, lw=0.8, label=c.name)
    ax_t.set_xlabel("t (s)")
    ax_t.set_ylabel("elevation z (mm)")
    ax_t.set_title(road.description, fontsize=8)
    ax_t.legend(fontsize=8)
    ax_t.grid(alpha=0.3)

    lo, hi = iso8608.DEFAULT_BAND_CYCLES_M
    band = np.geomspace(lo, hi, 200)
    for i, c in enumerate(contacts):
        n, g = spatial_psd(d[i], z[i])
        keep = g > 0
        if np.any(keep):
            ax_n.loglog(n[keep], g[keep], lw=0.8, label=f"{c.name} (Welch)")
    for i, name in enumerate(iso8608.CLASS_NAMES):
        if i > 0:
            ax_n.loglog(band, iso8608.gd(band, iso8608.class_limits(name)[0]), color="0.6", lw=0.6)
        ax_n.text(hi * 1.05, float(iso8608.gd(hi, iso8608.class_gd_n0(name))), name, fontsize=7,
                  va="center", color="0.4")
    gd_n0 = getattr(road, "gd_n0_m3", None)
    if gd_n0 is not None:
        w = getattr(road, "waviness", 2.0)
        cls = road.spec.get("class")
        label = f"class {cls} mean" if cls else "description Gd"
        ax_n.loglog(band, iso8608.gd(band, gd_n0, w), "k--", lw=1.2, label=f"{label} ({gd_n0:g} m^3)")
        if cls:
            lower, upper = iso8608.class_limits(cls)
            for value in (lower, upper):
                if 0 < value < math.inf:
                    ax_n.loglog(band, iso8608.gd(band, value, w), "k:", lw=1.0)
    # keep the decades that matter: from below class A at the band top to above the data
    tops = [line.get_ydata().max() for line in ax_n.get_lines() if line.get_label().endswith("(Welch)")]
    top = max(tops + [float(iso8608.gd(lo, gd_n0 if gd_n0 is not None else iso8608.class_gd_n0("C")))])
    ax_n.set_ylim(float(iso8608.gd(hi, iso8608.class_gd_n0("A"))) / 1e3, top * 10.0)
    ax_n.axvspan(lo, hi, color="0.9", zorder=0)
    ax_n.set_xlabel("spatial frequency n (cycles/m)")
    ax_n.set_ylabel("displacement PSD Gd(n) (m^3)")
    ax_n.set_title("ISO 8608 classes A-H: grey lines are class limits, shaded the classification band",
                   fontsize=8)
    ax_n.legend(fontsize=8)
    ax_n.grid(alpha=0.3, which="both")
    try:
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise ConfigError(f"cannot write ({exc.strerror})", source=str(out)) from None
    finally:
        plt.close(fig)


def run_show(args) -> int:
    """``road show``: plot of the profile per contact and its spatial PSD."""
    out = _output(args.out, ".png", getattr(args, "overwrite", False))
    road, contacts, t = _prepare(args)
    plot_road(road, contacts, t, out)
    print(f"wrote {out} ({road.description})")
    return 0
