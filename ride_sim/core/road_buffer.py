"""The plant loop's road samples: taken from one publisher, kept until their step, held when lost.

See :class:`RoadBuffer`; the timing rules around it are :mod:`ride_sim.core.plant_loop`'s.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ride_sim.core.loop_records import FaultLog, LoopCounters


class RoadBuffer:
    """Road samples (z and dz/dt per contact) waiting for their step, and the sample held.

    Samples are taken from one publisher (``source``): the first whose sample fits. A sample of
    another publisher, or a second one for a step, is rejected, counted
    (``counters.road_rejected``) and recorded (``road_rejected``, throttled). When step k has
    no sample, the last one is held and ``road_missing`` recorded (``road_recovered`` when
    samples return).

    Args:
        contact_names: The model's contacts, in the order of a sample's columns.
        counters: The loop's counters (``road_rejected``, ``road_held_steps``).
        log: The loop's fault log.
        timeout_s: lockstep: how long step k waits for its sample before the road is lost, s.
        max_ahead: How many steps ahead of the current one a sample may be (others: ignored).
    """

    def __init__(
        self,
        contact_names: Sequence[str],
        counters: LoopCounters,
        log: FaultLog,
        *,
        timeout_s: float,
        max_ahead: int,
    ):
        self.contact_names = list(contact_names)
        self.width = 2 * len(self.contact_names)  # z then dz/dt per contact
        self.counters = counters
        self.log = log
        self.timeout_s = float(timeout_s)
        self.max_ahead = max_ahead
        self.samples: dict[int, np.ndarray] = {}  # step -> z then dz/dt (width values)
        self.held = np.zeros(self.width)  # the sample of the last step that had one
        self.loaded = -1  # the step whose sample was loaded last (see load)
        self.source: object | None = None  # the road publisher the buffer is locked to
        self.missing = False  # the road is lost (the held sample is used)
        self.last_wall_s: float | None = None  # wall time of the latest sample taken, s
        self.wait_since: float | None = None  # lockstep: since when the current step waits, s

    def add(
        self,
        k: int,
        step: int,
        names: Sequence[str],
        z: Sequence[float],
        vz: Sequence[float],
        wall_s: float | None = None,
        *,
        source: object | None = None,
        source_allowed: bool = True,
        source_name: str | None = None,
    ) -> bool:
        """Take one road sample (z and dz/dt per contact, 1-D) for ``step``, as :meth:`add_block`.

        Returns:
            Whether it was taken (False: it does not fit the model, or was rejected).
        """
        z = np.asarray(z, dtype=float)
        vz = np.asarray(vz, dtype=float)
        if z.ndim != 1 or vz.ndim != 1:
            return False
        return (
            self.add_block(
                k,
                [step],
                names,
                z[np.newaxis, :],
                vz[np.newaxis, :],
                wall_s,
                source=source,
                source_allowed=source_allowed,
                source_name=source_name,
            )
            == 1
        )

    def add_block(
        self,
        k: int,
        steps: Sequence[int],
        names: Sequence[str],
        z: np.ndarray,
        vz: np.ndarray,
        wall_s: float | None = None,
        *,
        source: object | None = None,
        source_allowed: bool = True,
        source_name: str | None = None,
    ) -> int:
        """Take road samples for ``steps``.

        The checks that hold for the whole block (its names and shape, which samples are finite)
        run once, not once per sample. A publisher with ``source_allowed`` False (known not to be
        the run's road node) has its samples rejected, counted and recorded, and never becomes the
        source, however early it publishes.

        Args:
            k: The loop's current step (older samples, and those beyond ``max_ahead``, are ignored).
            steps: The step of each sample.
            names: The contact names of the columns (must equal ``contact_names``).
            z: Road heights, shape (len(steps), contacts), m.
            vz: Road height rates, shape (len(steps), contacts), m/s.
            wall_s: Wall time of arrival, s (None: not tracked).
            source: The publisher (any hashable; None: unknown).
            source_allowed: False for a publisher known not to be the run's road node.
            source_name: That publisher's node, for the record.

        Returns:
            How many samples were taken.
        """
        nc = len(self.contact_names)
        m = len(steps)
        if list(names) != self.contact_names or np.shape(z) != (m, nc) or np.shape(vz) != (m, nc):
            return 0
        if not source_allowed:
            self._reject(
                k,
                m,
                f"road samples from {source_name or 'a node'}, which is not the run's road node",
            )
            return 0
        values = np.concatenate([np.asarray(z, dtype=float), np.asarray(vz, dtype=float)], axis=1)
        finite = np.isfinite(values).all(axis=1).tolist()
        taken = 0
        for i, step in enumerate(steps):
            if not finite[i]:
                continue
            second = self.source is not None and source != self.source
            if not second and (step < k or step > k + self.max_ahead):
                continue
            if self.source is None:
                self.source = source
            elif second or step in self.samples or step == self.loaded:
                why = (
                    "from a second road publisher"
                    if source != self.source
                    else f"a second sample for step {step}"
                )
                self._reject(k, 1, f"road sample {why}")
                continue
            self.samples[step] = values[i]
            taken += 1
        if taken and wall_s is not None:
            self.last_wall_s = wall_s
        return taken

    def _reject(self, k: int, n: int, why: str) -> None:
        """Count ``n`` rejected road samples; record why (throttled)."""
        self.counters.road_rejected += n
        if self.log.due("road_rejected", k):
            self.log.record(
                k, "road_rejected", f"{why} ({self.counters.road_rejected} rejected so far)"
            )

    def put(self, step: int, values: np.ndarray) -> None:
        """Keep ``values`` (z then dz/dt per contact) for ``step``, unchecked (offline engine)."""
        self.samples[step] = values

    def ready(self, k: int) -> bool:
        """Whether step ``k``'s sample is in (or already loaded)."""
        return k in self.samples or self.loaded == k

    def expired(self, wall_s: float) -> bool:
        """Lockstep: whether the road is lost by wall time ``wall_s`` (s).

        Lost: declared earlier, or the current step has waited longer than ``timeout_s`` for its
        sample.
        """
        if self.missing:
            return True
        since = self.wait_since
        return since is not None and wall_s - since > self.timeout_s

    def load(self, k: int, u: np.ndarray) -> None:
        """Write step ``k``'s sample (or the held one, when it is missing) into ``u[:width]``.

        Records ``road_missing`` at the first step without a sample and ``road_recovered`` at
        the first step with one again; counts the steps run on a held sample.
        """
        road = self.samples.pop(k, None)
        if road is not None and not self.missing:  # (the usual case first)
            self.held = road
        elif road is None:
            self.counters.road_held_steps += 1
            if not self.missing:
                self.missing = True
                self.log.record(
                    k, "road_missing", f"no road sample for step {k}: holding the last one"
                )
        else:
            if self.missing:
                self.missing = False
                self.log.record(k, "road_recovered", f"road samples back at step {k}")
            self.held = road
        u[: self.width] = self.held
        self.loaded = k
