"""Road profiles under the tyre contacts, as data and as a figure.

The CSV of ``ride-sim road export`` and the plot of ``ride-sim road show`` (time history and
spatial PSD against the ISO 8608 classes).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ride_sim.core.contact import Contact
from ride_sim.core.errors import ConfigError
from ride_sim.core.files import atomic_output

from ride_road.profile import RoadProfile


def sample_times(duration_s: float, rate_hz: float) -> np.ndarray:
    """0, 1/rate, ... up to and including duration (when it is a whole number of samples)."""
    for key, value in (("--duration", duration_s), ("--rate", rate_hz)):
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(
                f"must be a finite number > 0, got {value:g}", source="argument", key=key
            )
    count = math.floor(duration_s * rate_hz + 1e-9) + 1
    if count > 50_000_000:
        raise ConfigError(f"{count} samples is too many", source="argument", key="--rate")
    return np.arange(count) / rate_hz


#: The fewest samples ``road show`` estimates a PSD from: one Welch segment of 256 points (fewer
#: give a handful of spectral lines, or none, and a plot that looks like an answer).
MIN_PSD_SAMPLES = 256


def check_psd_samples(duration_s: float, rate_hz: float) -> None:
    """Refuse a PSD of fewer than :data:`MIN_PSD_SAMPLES` samples, naming both options."""
    count = math.floor(duration_s * rate_hz + 1e-9) + 1
    if count < MIN_PSD_SAMPLES:
        raise ConfigError(
            f"{count} samples ({duration_s:g} s at {rate_hz:g} Hz) are too few for the PSD: road "
            "show "
            f"needs at least {MIN_PSD_SAMPLES} (raise --duration or --rate)",
            source="argument",
            key="--duration x --rate",
        )


def export_csv(road: RoadProfile, contacts: list[Contact], t_s: np.ndarray, out: Path) -> None:
    """Write the elevation under every contact at times ``t_s`` as CSV.

    Columns ``t``, then one per contact.

    Values in s and m; the file is written whole or not at all.

    Raises:
        ConfigError: contact names that are not unique, hold a comma or are ``t``; a write that
            fails.
    """
    names = [c.name for c in contacts]
    if len(set(names)) != len(names) or "t" in names or any("," in n for n in names):
        raise ConfigError(
            f"contact names must be unique, without commas and not 't': {names}",
            source="argument",
            key="--model",
        )
    z, _ = road.sample(t_s, contacts)
    data = np.column_stack([t_s, z.T])
    try:
        with atomic_output(out) as tmp:  # whole or not at all: a full disk leaves no short CSV
            np.savetxt(
                tmp, data, delimiter=",", header=",".join(["t", *names]), comments="", fmt="%.10g"
            )
    except OSError as exc:
        raise ConfigError(f"cannot write ({exc.strerror})", source=str(out)) from None


def spatial_psd(distance_m: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided displacement PSD (m^3) of z over distance, in cycles/m (Welch, Hann, 50 %)."""
    from scipy.signal import welch

    span = distance_m[-1] - distance_m[0]
    if z.size < 16 or span <= 0:
        return np.empty(0), np.empty(0)
    dx = span / (z.size - 1)
    if not np.allclose(np.diff(distance_m), dx, rtol=1e-6, atol=1e-12):
        grid = distance_m[0] + np.arange(z.size) * dx  # variable speed: resample on even steps
        z = np.interp(grid, distance_m, z)
    nperseg = int(min(z.size, max(256, 2 ** int(math.log2(max(z.size // 8, 1))))))
    n, g = welch(z, fs=1.0 / dx, nperseg=nperseg)
    return n[1:], g[1:]


def plot_road(road: RoadProfile, contacts: list[Contact], t_s: np.ndarray, out: Path) -> None:
    """Plot the elevation under every contact against time, and its spatial PSD against ISO 8608.

    Raises:
        ConfigError: fewer than MIN_PSD_SAMPLES samples; a write that fails.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ride_road import iso8608

    if t_s.size < MIN_PSD_SAMPLES:
        raise ConfigError(
            f"{t_s.size} samples are too few for the PSD: at least {MIN_PSD_SAMPLES}",
            source="argument",
            key="--duration x --rate",
        )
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
        ax_n.text(
            hi * 1.05,
            float(iso8608.gd(hi, iso8608.class_gd_n0(name))),
            name,
            fontsize=7,
            va="center",
            color="0.4",
        )
    gd_n0 = getattr(road, "gd_n0_m3", None)
    if gd_n0 is not None:
        w = getattr(road, "waviness", 2.0)
        cls = road.spec.get("class")
        label = f"class {cls} mean" if cls else "description Gd"
        ax_n.loglog(
            band, iso8608.gd(band, gd_n0, w), "k--", lw=1.2, label=f"{label} ({gd_n0:g} m^3)"
        )
        if cls:
            lower, upper = iso8608.class_limits(cls)
            for value in (lower, upper):
                if 0 < value < math.inf:
                    ax_n.loglog(band, iso8608.gd(band, value, w), "k:", lw=1.0)
    # keep the decades that matter: from below class A at the band top to above the data
    tops = [
        line.get_ydata().max() for line in ax_n.get_lines() if line.get_label().endswith("(Welch)")
    ]
    top = max(
        tops + [float(iso8608.gd(lo, gd_n0 if gd_n0 is not None else iso8608.class_gd_n0("C")))]
    )
    ax_n.set_ylim(float(iso8608.gd(hi, iso8608.class_gd_n0("A"))) / 1e3, top * 10.0)
    ax_n.axvspan(lo, hi, color="0.9", zorder=0)
    ax_n.set_xlabel("spatial frequency n (cycles/m)")
    ax_n.set_ylabel("displacement PSD Gd(n) (m^3)")
    ax_n.set_title(
        "ISO 8608 classes A-H: grey lines are class limits, shaded the classification band",
        fontsize=8,
    )
    ax_n.legend(fontsize=8)
    ax_n.grid(alpha=0.3, which="both")
    try:
        with atomic_output(out) as tmp:
            fig.savefig(tmp, dpi=110)
    except OSError as exc:
        raise ConfigError(f"cannot write ({exc.strerror})", source=str(out)) from None
    finally:
        plt.close(fig)
