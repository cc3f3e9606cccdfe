"""Tyre contact points: where each wheel touches the road, relative to the vehicle reference.

Conventions (docs/CONVENTIONS.md): x is positive FORWARD from the vehicle reference point (the
sprung-mass CG), y positive LEFT. A quarter car has one contact at x = 0; a half car has front at
x = +a and rear at x = -b; a full car has four contacts with y = +-track/2.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Contact:
    """One tyre contact point: a name and its offsets x_m (forward) and y_m (left), in m."""

    name: str
    x_m: float = 0.0
    y_m: float = 0.0
