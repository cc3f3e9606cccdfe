"""Measured road profiles read from a CSV file of distance and elevation.

One ``distance_m, elevation_m`` pair per line (an optional header naming those columns; ``#``
comments; blank lines skipped). Distances must be finite and strictly increasing, elevations
finite, at least two points; an elevation within +-1 km (:data:`MAX_ELEVATION_M`), a distance
within +-1e9 m, points at least :data:`MIN_SPACING_M` apart, UTF-8 text of at most 100 MB. Any
bad line is refused with its line number. Between points the elevation is interpolated
linearly and dz/dd is the slope of the segment (the one ahead on a point); beyond the ends the
end values are held or zero. Keys: ride_road/README.md, "Description schema"; the format in
full: ride_road/README.md, "Measured CSV".
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from ride_sim.core.config import Section
from ride_sim.core.errors import ConfigError

from ride_road.common import Common
from ride_road.profile import RoadProfile

BEYOND = ("hold", "zero")
_NODE_SNAP_M = 1e-9
MAX_ELEVATION_M = 1000.0  # beyond: not a road profile in metres (and z * k soon overflows)
MAX_DISTANCE_M = 1e9
MIN_SPACING_M = 1e-6  # closer points give slopes (dz/dt) of no physical meaning
MAX_CSV_BYTES = 100 * 1000**2


def read_profile_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(distance_m, elevation_m) arrays of a profile CSV; ConfigError naming the line on errors."""
    from ride_sim.core.config import read_text_file

    path = Path(path)
    where = str(path)
    text = read_text_file(path, max_bytes=MAX_CSV_BYTES, what="profile CSV")
    columns: tuple[int, int] | None = None
    width: int | None = None
    distance: list[float] = []
    elevation: list[float] = []
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = [f.strip() for f in content.split(",")]
        if columns is None and not distance:
            if not _looks_numeric(fields[0]):
                names = [f.lower() for f in fields]
                missing = [n for n in ("distance_m", "elevation_m") if n not in names]
                if missing:
                    raise ConfigError(
                        f"line {number}: header must name distance_m and elevation_m "
                        f"(got {', '.join(fields)})",
                        source=where,
                    )
                columns = (names.index("distance_m"), names.index("elevation_m"))
                width = len(fields)
                continue
            columns, width = (0, 1), 2
        if width is not None and len(fields) != width:
            raise ConfigError(
                f"line {number}: expected {width} values, got {len(fields)} ({content!r})",
                source=where,
            )
        values = []
        for name, col in zip(("distance", "elevation"), columns):
            try:
                value = float(fields[col])
            except ValueError:
                raise ConfigError(
                    f"line {number}: {name} {fields[col]!r} is not a number", source=where
                ) from None
            if not math.isfinite(value):
                raise ConfigError(
                    f"line {number}: {name} {fields[col]} is not finite", source=where
                )
            limit = MAX_ELEVATION_M if name == "elevation" else MAX_DISTANCE_M
            if abs(value) > limit:
                raise ConfigError(
                    f"line {number}: {name} {fields[col]} m is not plausible (a road profile in "
                    f"metres has |{name}| <= {limit:g} m)",
                    source=where,
                )
            values.append(value)
        if distance and values[0] <= distance[-1]:
            raise ConfigError(
                f"line {number}: distance {values[0]:g} is not greater than the previous "
                f"{distance[-1]:g}",
                source=where,
            )
        if distance and values[0] - distance[-1] < MIN_SPACING_M:
            raise ConfigError(
                f"line {number}: distance {values[0]:.12g} is only {values[0] - distance[-1]:.3g} "
                "m "
                f"after the previous point (at least {MIN_SPACING_M:g} m apart, or the slope is "
                f"meaningless)",
                source=where,
            )
        distance.append(values[0])
        elevation.append(values[1])
    if len(distance) < 2:
        raise ConfigError(f"need at least two profile points, found {len(distance)}", source=where)
    return np.array(distance), np.array(elevation)


def _looks_numeric(field: str) -> bool:
    try:
        float(field)
    except ValueError:
        return False
    return True


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of the file at ``path``, as lowercase hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class MeasuredProfile(RoadProfile):
    """A profile from data: linear interpolation of (distance, elevation) points."""

    kind = "measured"

    def __init__(
        self,
        *,
        distance_m: np.ndarray,
        elevation_m: np.ndarray,
        offset_m: float,
        beyond: str,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.points_distance_m = distance_m - offset_m
        self.points_elevation_m = elevation_m
        self.beyond = beyond
        self._slopes = np.diff(elevation_m) / np.diff(self.points_distance_m)

    def _elevation(self, d, contact):
        x, y = self.points_distance_m, self.points_elevation_m
        z = np.interp(d, x, y)
        # within 1 nm before a point counts as on it: a point always gets the slope ahead
        segment = np.searchsorted(x, d + _NODE_SNAP_M, side="right") - 1
        inside = (segment >= 0) & (segment < x.size - 1)
        slope = np.where(inside, self._slopes[np.clip(segment, 0, x.size - 2)], 0.0)
        if self.beyond == "zero":
            z = np.where((d < x[0]) | (d > x[-1]), 0.0, z)
        return z, slope


def build_measured(sec: Section, common: Common) -> RoadProfile:
    """The measured road of a ``type: measured`` description section.

    A relative ``file`` is relative to the folder of the description file (or the current folder
    when the description has no file).

    Args:
        sec: the description's keys.
        common: the keys every road shares (speed, description, source).

    Returns:
        The road profile.

    Raises:
        ConfigError: no such file, a bad line, a SHA-256 that differs, a value out of range.
    """
    raw_file = sec.string("file")
    path = Path(raw_file).expanduser()
    if not path.is_absolute():
        base = Path(common.source).parent if Path(common.source).is_file() else Path.cwd()
        path = base / path
    path = path.resolve()
    if not path.is_file():
        raise sec.error("file", f"no such file '{path}'")
    offset = sec.number("distance_offset_m", 0.0)
    beyond = sec.string("beyond_ends", "hold", choices=BEYOND)
    # first: it refuses an unreadable, huge or binary file
    distance, elevation = read_profile_csv(path)
    try:
        digest = file_sha256(path)
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror or exc})", source=str(path)) from None
    if sec.has("sha256"):
        expected = sec.string("sha256").lower()
        if expected != digest:
            raise sec.error("sha256", f"{path} has SHA-256 {digest}, not the recorded {expected}")
    params = {
        "file": str(path),
        "distance_offset_m": offset,
        "beyond_ends": beyond,
        "sha256": digest,
    }
    auto = (
        f"measured profile {path.name}: {distance.size} points over "
        f"{distance[0]:g}-{distance[-1]:g} m "
        f"(offset {offset:g} m, {beyond} beyond the ends) at {common.speed.nominal_m_s:g} m/s"
    )
    return MeasuredProfile(
        distance_m=distance,
        elevation_m=elevation,
        offset_m=offset,
        beyond=beyond,
        spec=common.spec(params),
        speed=common.speed,
        description=common.describe(auto),
    )


BUILDERS = {"measured": build_measured}
