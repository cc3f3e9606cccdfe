"""ride_sim.wire.blocks: the plant's state and outputs messages, a block of steps each."""

import numpy as np
import pytest

from ride_sim.wire.blocks import PlantBlocks, StateOutputBlocks
from ride_sim.core.runconfig import RunConfig
from ride_sim.wire.topics import outputs_topic_names


def _model():
    return RunConfig(model="quarter_car", road="iso8608_C", controller="passive").build_model()


def _rows(model, n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, len(model.output_names))), rng.normal(size=(n, len(model.input_names)))


def test_plant_blocks_are_the_blocks_of_the_columns_picked_by_name():
    """Whole vectors in, the messages of StateOutputBlocks fed each DOF's pos/vel/acc and the
    outputs topic's names (looked up here by name, step by step) out, byte for byte; the last
    block is shorter."""
    model = _model()
    names, inputs = list(model.output_names), list(model.input_names)
    outputs_names = outputs_topic_names(model)
    y, u = _rows(model, 23)
    ours = PlantBlocks(model, 5, 1000.0)
    theirs = StateOutputBlocks(list(model.dof_names), outputs_names, 5, 1000.0)
    got, want = [], []
    for k in range(23):
        got.append(ours.add(k, y[k], u[k]))
        pick = {n: (y[k, names.index(n)] if n in names else u[k, inputs.index(n)]) for n in outputs_names}
        want.append(theirs.add(k, [y[k, names.index(f"{d}.pos")] for d in model.dof_names],
                               [y[k, names.index(f"{d}.vel")] for d in model.dof_names],
                               [y[k, names.index(f"{d}.acc")] for d in model.dof_names],
                               [pick[n] for n in outputs_names]))
    got.append(ours.flush())
    want.append(theirs.flush())
    assert [b is None for b in got] == [b is None for b in want]
    assert sum(b is not None for b in got) == 5  # 4 full blocks and the last 3 steps
    assert got == want
    assert ours.first_non_finite_step is None


def test_plant_blocks_name_the_first_step_with_a_non_finite_output():
    model = _model()
    y, u = _rows(model, 20)
    y[13, 2] = np.nan
    y[17, 0] = np.inf
    u[4, 0] = np.nan  # an input is not an output: not reported
    blocks = PlantBlocks(model, 5, 1000.0)
    seen = []
    for k in range(20):
        blocks.add(k, y[k], u[k])
        seen.append(blocks.first_non_finite_step)
    assert seen[:14] == [None] * 14  # known once the block of steps 10-14 is out
    assert seen[14:] == [13] * 6


def test_plant_blocks_refuse_a_gap_in_the_steps():
    model = _model()
    y, u = _rows(model, 3)
    blocks = PlantBlocks(model, 5, 1000.0)
    blocks.add(7, y[0], u[0])
    with pytest.raises(ValueError, match="consecutive"):
        blocks.add(9, y[1], u[1])
