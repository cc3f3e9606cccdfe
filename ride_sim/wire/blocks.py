"""The plant's /ride_sim/state and /ride_sim/outputs messages: consecutive steps in blocks.

A block is a trajectory_msgs/JointTrajectory (:class:`ride_sim.wire.cdr.TrajectoryBlockEncoder`)
of ``samples`` steps, the last block of a run possibly shorter: ``header.stamp`` = t_k of its
first step, one point per step with ``time_from_start`` = that step's t_k minus the stamp. The
state block's points hold the DOF displacements, velocities and absolute accelerations; the
outputs block's points hold every other output and the road inputs that acted, as
``positions``. The plant node and the offline bag writer both build their blocks here, so a
co-simulation's bag and an offline one hold the same messages: :class:`PlantBlocks` takes the
plant's whole output and input vectors a step and picks the columns of the two messages once
per block.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from ride_sim.wire.cdr import TrajectoryBlockEncoder
from ride_sim.core.simtime import stamp_ns


class Block(NamedTuple):
    """One block of steps, encoded.

    Attributes:
        stamp_ns: t_k of the block's first step, ns.
        state: the /ride_sim/state message (CDR bytes).
        outputs: the /ride_sim/outputs message (CDR bytes).
    """

    stamp_ns: int  # t_k of the block's first step
    state: bytes  # the /ride_sim/state message (CDR)
    outputs: bytes  # the /ride_sim/outputs message (CDR)


class _StepRows:
    """The bookkeeping of both block builders: rows of consecutive steps, ``samples`` at most."""

    def __init__(self, samples: int):
        if samples < 1:
            raise ValueError(f"a block holds at least one step, got {samples}")
        self.samples = int(samples)
        self._n = 0
        self._first = 0

    def _row(self, step: int) -> int:
        """The row of ``step`` (steps come in order, one block after the other)."""
        i = self._n
        if i == 0:
            self._first = step
        elif step != self._first + i:
            raise ValueError(
                f"step {step} after step {self._first + i - 1}: a block holds consecutive steps"
            )
        return i

    def _added(self) -> Block | None:
        """A row is in: the block once it is full, else None."""
        self._n += 1
        return self.flush() if self._n == self.samples else None

    def _take(self) -> int:
        """How many rows are in; the next row starts a new block."""
        n, self._n = self._n, 0
        return n

    def flush(self) -> Block | None:
        raise NotImplementedError


class StateOutputBlocks(_StepRows):
    """Collect one row per step; hand back a :class:`Block` whenever ``samples`` steps are in.

    :meth:`add` returns the full block; :meth:`flush` returns what is left at the end.

    Args:
        dof_names: the model's DOF names (the state message's joint names).
        outputs_names: the outputs message's joint names.
        samples: steps per block.
        rate_hz: the loop rate in Hz (the points' time_from_start).
    """

    def __init__(
        self, dof_names: Sequence[str], outputs_names: Sequence[str], samples: int, rate_hz: float
    ):
        super().__init__(samples)
        self.rate_hz = float(rate_hz)
        self._state = TrajectoryBlockEncoder(
            list(dof_names), ("positions", "velocities", "accelerations")
        )
        self._outputs = TrajectoryBlockEncoder(list(outputs_names), ("positions",))
        n_dof = len(dof_names)
        self._pos = np.empty((self.samples, n_dof))
        self._vel = np.empty((self.samples, n_dof))
        self._acc = np.empty((self.samples, n_dof))
        self._out = np.empty((self.samples, len(outputs_names)))

    def add(
        self,
        step: int,
        position: np.ndarray,
        velocity: np.ndarray,
        acceleration: np.ndarray,
        outputs: np.ndarray,
    ) -> Block | None:
        """Step ``step``'s row (steps come in order); the block once it is full, else None."""
        i = self._row(step)
        self._pos[i] = position
        self._vel[i] = velocity
        self._acc[i] = acceleration
        self._out[i] = outputs
        return self._added()

    def flush(self) -> Block | None:
        """The block of the steps collected so far (None when there are none)."""
        n = self._take()
        if n == 0:
            return None
        return self.encode(self._first, self._pos[:n], self._vel[:n], self._acc[:n], self._out[:n])

    def encode(
        self,
        first_step: int,
        position: np.ndarray,
        velocity: np.ndarray,
        acceleration: np.ndarray,
        outputs: np.ndarray,
    ) -> Block:
        """The block of ``len(position)`` consecutive steps from ``first_step`` (rows: steps)."""
        first = stamp_ns(first_step, self.rate_hz)
        offsets = [stamp_ns(first_step + i, self.rate_hz) - first for i in range(len(position))]
        return Block(
            first,
            self._state.encode(first, offsets, position, velocity, acceleration),
            self._outputs.encode(first, offsets, outputs),
        )


class PlantBlocks(_StepRows):
    """The plant's blocks, built from its output vector y and input vector u of each step.

    y is in ``model.output_names`` order, u in ``model.input_names`` order. A step costs one copy of
    each vector (:meth:`add`); the columns of the state message (each DOF's ``.pos``, ``.vel``,
    ``.acc``) and of the outputs message (the other outputs, then the road inputs:
    :func:`ride_sim.wire.topics.outputs_topic_names`) are picked once per block, when it is encoded,
    and the block is checked for non-finite outputs then too (:attr:`first_non_finite_step`). The
    messages are those of :class:`StateOutputBlocks` fed the same rows.

    Args:
        model: the plant's model.
        samples: steps per block.
        rate_hz: the loop rate in Hz.
    """

    def __init__(self, model, samples: int, rate_hz: float):
        from ride_sim.wire.topics import outputs_topic_names

        out_names = list(model.output_names)
        in_names = list(model.input_names)
        outputs_names = outputs_topic_names(model)
        super().__init__(samples)
        self._encoder = StateOutputBlocks(list(model.dof_names), outputs_names, samples, rate_hz)
        self._pos = np.array([out_names.index(f"{d}.pos") for d in model.dof_names], dtype=int)
        self._vel = np.array([out_names.index(f"{d}.vel") for d in model.dof_names], dtype=int)
        self._acc = np.array([out_names.index(f"{d}.acc") for d in model.dof_names], dtype=int)
        self._out_cols = np.array(
            [out_names.index(x) for x in outputs_names if x in out_names], dtype=int
        )
        self._road_cols = np.array(
            [in_names.index(x) for x in outputs_names if x.startswith("road.")], dtype=int
        )
        self._y = np.empty((self.samples, len(out_names)))
        self._u = np.empty((self.samples, len(in_names)))
        #: the first step whose outputs were not all finite (None: none so far), known once its
        #: block is out
        self.first_non_finite_step: int | None = None

    def add(self, step: int, outputs: np.ndarray, inputs: np.ndarray) -> Block | None:
        """Take step ``step``'s outputs y and inputs u (steps come in order).

        Returns:
            The block once it is full, else None.
        """
        i = self._row(step)
        self._y[i] = outputs
        self._u[i] = inputs
        return self._added()

    def flush(self) -> Block | None:
        """The block of the steps collected so far (None when there are none)."""
        n = self._take()
        if n == 0:
            return None
        y = self._y[:n]
        finite = np.isfinite(y).all(axis=1)
        if self.first_non_finite_step is None and not finite.all():
            self.first_non_finite_step = self._first + int(np.argmin(finite))
        outputs = np.concatenate([y[:, self._out_cols], self._u[:n, self._road_cols]], axis=1)
        return self._encoder.encode(
            self._first, y[:, self._pos], y[:, self._vel], y[:, self._acc], outputs
        )
