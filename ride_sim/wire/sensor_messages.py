"""The plant's measurement messages: plant outputs through the sensor models, as JointState CDR.

Free of ROS: :class:`SensorMessages` turns the plant outputs of a step into the bytes the plant
publishes on the sensor topic (:data:`ride_sim.wire.topics.SENSORS`) and keeps the last one,
which the plant sends again while its answer is overdue.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ride_sim.core.simtime import stamp_ns
from ride_sim.wire.cdr import JointStateEncoder


class SensorMessages:
    """Measurement messages of the named plant outputs, stamped with their step's sim time.

    Args:
        output_index: The column of each sensor in the plant outputs (``Model.output_index``).
        sensor_names: The outputs measured, in message order.
        stage: The sensor models applied as the offline engine applies them (noise, bias,
            quantisation; ``SensorStage.apply``), or None for ideal sensors.
        token: The run token, sent in ``header.frame_id``.
        rate_hz: The loop rate (step k is stamped k / rate_hz), Hz.
    """

    def __init__(
        self, output_index, sensor_names: Sequence[str], stage: Any, token: str, rate_hz: float
    ):
        self.names = list(sensor_names)
        self.cols = np.array([output_index(n) for n in self.names], dtype=int)
        self.stage = stage
        self.rate_hz = rate_hz
        self._encoder = JointStateEncoder(self.names, ("position",), frame_id=token)
        self.last = b""  # the newest message encoded
        self.sent_wall = 0.0  # when a measurement last went out, s (see mark_sent)

    def encode(self, k: int, y: np.ndarray) -> bytes:
        """The message of step ``k`` from the plant outputs ``y`` (kept as :attr:`last`).

        Args:
            k: The step (its sim time is the stamp).
            y: The plant outputs at t_k, one per model output.

        Returns:
            The JointState CDR bytes (positions: the sensor readings, SI units).
        """
        readings = y[self.cols] if self.stage is None else self.stage.apply(y[self.cols])
        self.last = self._encoder.encode(stamp_ns(k, self.rate_hz), readings)
        return self.last

    def mark_sent(self, wall_s: float) -> None:
        """A measurement went out at ``wall_s`` (the re-send timer counts from it)."""
        self.sent_wall = wall_s
