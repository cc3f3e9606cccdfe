"""Build a road profile from its description (a dict, usually one YAML file in config/roads/).

Common keys of every description (defaults in brackets):

- ``type``: flat, half_sine_bump, haversine_bump, step, pothole, sine, sine_sweep (see
  :mod:`ride_road.events`), iso8608 (:mod:`ride_road.iso8608`) or measured
  (:mod:`ride_road.measured`);
- ``speed_m_s`` [20]: constant (nominal) speed of the vehicle reference;
- ``speed_profile`` [none]: [[t_s, speed_m_s], ...] piecewise-linear speed (see
  :mod:`ride_road.speed`);
- ``description`` [generated]: a one-line text that replaces the generated description.

Unknown keys are refused (a typo must not pass silently), as are values out of range, each with
the file and key named.
"""

from __future__ import annotations

import os

from ride_sim.core import config
from ride_sim.core.config import Section
from ride_sim.core.parameters import whole_number

from ride_road import events, iso8608, measured
from ride_road.common import Common
from ride_road.profile import RoadProfile
from ride_road.speed import parse_speed

BUILDERS = {**events.BUILDERS, **iso8608.BUILDERS, **measured.BUILDERS}


def build_road(
    spec: dict, *, source: str = "road", seed: int | None = None, speed_m_s: float | None = None
) -> RoadProfile:
    """A road profile from a description dict.

    ``source`` names the description in errors (a file path; a relative CSV path of a measured
    profile is resolved against its folder when it is an existing file). ``seed`` overrides the
    description's seed (random roads; ignored by deterministic ones); ``speed_m_s`` overrides its
    constant speed.
    """
    if seed is not None:
        seed = whole_number(seed, "seed", source="argument", minimum=0)
    sec = Section(spec, source=source)
    kind = sec.string("type", choices=sorted(BUILDERS))
    speed = parse_speed(sec, override_m_s=speed_m_s)
    user_description = sec.string("description") if sec.has("description") else None
    if user_description is not None and ("\n" in user_description or not user_description.strip()):
        raise sec.error("description", "must be one non-empty line")
    common = Common(
        kind=kind, speed=speed, source=source, user_description=user_description, seed_override=seed
    )
    profile = BUILDERS[kind](sec, common)
    sec.finish()
    return profile


def load_road(
    name_or_path: str | os.PathLike, *, seed: int | None = None, speed_m_s: float | None = None
) -> RoadProfile:
    """A road by shipped name (``config/roads/<name>.yaml``) or path to a description file."""
    data, path = config.load("roads", name_or_path)
    return build_road(data, source=str(path), seed=seed, speed_m_s=speed_m_s)


def road_for_run(config) -> RoadProfile:
    """The road of a run: a RunConfig's ``road``, ``seed`` and ``speed``."""
    return load_road(config.road, seed=config.seed, speed_m_s=config.speed)


def shipped_roads() -> list[str]:
    """Names of the road descriptions shipped in config/roads/."""
    return config.shipped_names("roads")
