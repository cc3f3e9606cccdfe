"""How two runs are compared: relative error per output, on the scale of what it is made of.

A link's deflection (rate) is the difference of its two ends' displacements (velocities). For the
nearly rigid human links (6.8e6 N/m) it is 1e4 times smaller than the motions it is the
difference of, so round-off in those motions shows up 1e4 times larger relative to it. Such an
output is therefore compared on the scale of its ends' motion; every other output on its own.
"""

from __future__ import annotations

import numpy as np


def output_scales(model, outputs: np.ndarray) -> np.ndarray:
    scale = np.abs(outputs).max(axis=0)
    names = model.output_names
    for link in model.links:
        for suffix, kind in (("deflection", "pos"), ("deflection_rate", "vel")):
            i = names.index(f"{link.name}.{suffix}")
            ends = [f"{p.body}.z.{kind}" for p in (link.lower, link.upper) if p.body is not None]
            scale[i] = max([scale[i]] + [np.abs(outputs[:, names.index(e)]).max() for e in ends])
    return np.where(scale > 0, scale, 1.0)


def max_relative_error(model, got: np.ndarray, expected: np.ndarray) -> float:
    return float(np.max(np.abs(got - expected) / output_scales(model, expected)))
