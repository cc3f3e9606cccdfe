"""What every road is to the loop: elevation and its rate under each tyre contact, over time.

A road is sampled at times t (s) for the model's contacts (:class:`ride_sim.core.contact.Contact`)
and returns z (m) and dz/dt (m/s), each of shape (n_contacts, n_t). The loop samples for a
zero-order hold of one period (``hold_s`` = 1 / rate): a road with a jump (an ideal step, a sharp
pothole edge) then puts the jump into the road velocity of the sample whose hold interval holds
it, so the impulse a damped tyre passes on is kept; a road without jumps ignores ``hold_s``.
Every road of ride_road implements this protocol (ride_road.profile.RoadProfile and its
subclasses); the offline engine, the road node and the sweeps call nothing else.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from ride_sim.core.contact import Contact


@runtime_checkable
class Road(Protocol):
    """A road under a moving vehicle.

    Attributes:
        spec: The resolved description (defaults included) that rebuilds this road; stored in
            the run's document so that a bag says which road it was.
        description: One line for logs and plot titles.
    """

    @property
    def spec(self) -> dict:
        """The resolved description that rebuilds this road."""
        ...

    @property
    def description(self) -> str:
        """One line for logs and plot titles."""
        ...

    def sample(
        self, t_s, contacts: Sequence[Contact], hold_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The elevation z (m) and dz/dt (m/s) at each contact and time.

        Args:
            t_s: Times, s, 1-D.
            contacts: The tyre contacts.
            hold_s: The period of the zero-order hold the samples drive (None: no hold; a jump
                then has dz/dt = 0).

        Returns:
            (z, dz/dt), each of shape (len(contacts), len(t_s)).
        """
        ...

    def sample_batch(
        self,
        t_s,
        contacts: Sequence[Contact],
        n_realisations: int,
        seed: int,
        hold_s: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The z (m) and dz/dt (m/s) of ``n_realisations`` realisations.

        Each of shape (n_realisations, n_contacts, n_t).

        Realisation i is the road built with seed ``seed + i`` (a deterministic road repeats its
        one realisation); ``hold_s`` as in :meth:`sample`.
        """
        ...
