"""ride_road: road profiles under the tyre contacts of a moving vehicle (no ROS in here).

>>> from ride_road import Contact, load_road
>>> road = load_road("seed_sine_bump")
>>> z, zdot = road.sample([0.0, 0.525], [Contact("front", 1.2), Contact("rear", -1.3)])

Every road evaluates one track at each contact's ground distance
d_i(t) = s(t) + (x_i - max_j x_j), so rear wheels follow the front ones with the wheelbase delay.
Left and right wheels see the same track by default (``lateral: identical``; random roads also
offer ``independent``). See :mod:`ride_road.profile` for the geometry, :mod:`ride_road.events`,
:mod:`ride_road.iso8608` and :mod:`ride_road.measured` for the road types and their keys.
"""

from ride_sim.core.contact import Contact

from ride_road.build import build_road, load_road, road_for_run, shipped_roads
from ride_road.profile import RoadProfile
from ride_road.speed import SpeedProfile

__all__ = [
    "Contact",
    "RoadProfile",
    "SpeedProfile",
    "build_road",
    "load_road",
    "road_for_run",
    "shipped_roads",
]
