"""How two runs are compared: relative error per output, on the scale of what it is made of.

A link's deflection (rate) is the difference of its two ends' displacements (velocities). For the
nearly rigid human links (6.8e6 N/m) it is 1e4 times smaller than the motions it is the
difference of, so round-off in those motions shows up 1e4 times larger relative to it. Such an
output is therefore compared on the scale of its ends' motion; every other output on its own.

The test suite and the benchmarks (bench/) both judge "equal" by this rule.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ride_sim.core.model import Model


def output_scales(model: Model, outputs: np.ndarray) -> np.ndarray:
    """The scale of each output column of ``outputs``, for relative comparisons.

    Args:
        model: the model whose output names label the columns.
        outputs: shape (n_steps, n_outputs), SI units.

    Returns:
        Shape (n_outputs,): each column's largest magnitude; for a link's deflection (rate) at
        least that of its ends' displacement (velocity), so a near-zero deflection is compared on
        the scale of the motion it is part of; 1 where a column is all zero.
    """
    scale = np.abs(outputs).max(axis=0)
    names = model.output_names
    for link in model.links:
        for suffix, kind in (("deflection", "pos"), ("deflection_rate", "vel")):
            i = names.index(f"{link.name}.{suffix}")
            ends = [f"{p.body}.z.{kind}" for p in (link.lower, link.upper) if p.body is not None]
            scale[i] = max([scale[i]] + [np.abs(outputs[:, names.index(e)]).max() for e in ends])
    return np.where(scale > 0, scale, 1.0)


def max_relative_error(model: Model, got: np.ndarray, expected: np.ndarray, columns=None) -> float:
    """Max |got - expected| / scale over the outputs.

    ``expected`` holds every model output (the scales of link deflections need their ends'
    motion); ``columns`` selects the outputs ``got`` holds (all by default).
    """
    scales = output_scales(model, expected)
    if columns is None:
        return float(np.max(np.abs(got - expected) / scales))
    return float(np.max(np.abs(np.asarray(got) - expected[:, columns]) / scales[columns]))
