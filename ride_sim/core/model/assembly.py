"""The assembled linear model: mass, stiffness and damping matrices, outputs and state space.

:class:`Model` is what :func:`~ride_sim.core.model.loading.load_model` returns: the description
(:mod:`ride_sim.core.model.schema` objects), M, K and C (generalised coordinates q = every body's
z, pitch and roll, small angles), the static equilibrium under gravity, and the continuous state
space of each mode (:func:`~ride_sim.core.model.statespace.assemble_matrices`). States are
deviations from static equilibrium: x = [q, dq/dt, actuator states].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ride_sim.core.contact import Contact
from ride_sim.core.errors import ConfigError
from ride_sim.core.model.schema import GRAVITY_M_S2, Actuator, Body, Link, Matrices, Mode, Point
from ride_sim.core.model.statespace import assemble_matrices, output_names_of


class Kinematics:
    """How the bodies' coordinates move the model's points (small angles).

    Attributes:
        dof_index: {DOF name: index of q}.
        contact_index: {contact name: index of the road inputs}.
        link_rows: Per link, (G, E): its deflection is G q - E r (r: road displacements).
        act_rows: Per actuator, G: its stroke is G q.
    """

    def __init__(
        self,
        dof_names: Sequence[str],
        contacts: Sequence[Contact],
        links: Sequence[Link],
        actuators: Sequence[Actuator],
    ):
        self.dof_index = {n: i for i, n in enumerate(dof_names)}
        self.contact_index = {c.name: i for i, c in enumerate(contacts)}
        self.link_rows = [
            (self.jac(link.upper) - self.jac(link.lower), self.road_row(link.lower))
            for link in links
        ]
        self.act_rows = [self.jac(a.upper) - self.jac(a.lower) for a in actuators]

    def jac(self, point: Point) -> np.ndarray:
        """Row mapping q to the vertical displacement of a point (zero for a road contact)."""
        row = np.zeros(len(self.dof_index))
        if point.body is None:
            return row
        row[self.dof_index[f"{point.body}.z"]] = 1.0
        if point.x_m:
            row[self.dof_index[f"{point.body}.pitch"]] = point.x_m
        if point.y_m:
            row[self.dof_index[f"{point.body}.roll"]] = point.y_m
        return row

    def road_row(self, point: Point) -> np.ndarray:
        """Row mapping road displacements to a link's lower end (1 marks its contact)."""
        row = np.zeros(len(self.contact_index))
        if point.contact is not None:
            row[self.contact_index[point.contact]] = 1.0
        return row


@dataclass
class Model:
    """An assembled linear model. Build it with :func:`load_model` or :func:`build_model`."""

    name: str
    description: str
    source: str
    bodies: list[Body]
    contacts: list[Contact]
    links: list[Link]
    actuators: list[Actuator]
    point_outputs: dict[str, Point]
    spec: dict
    dof_names: list[str] = field(init=False)
    M: np.ndarray = field(init=False)
    K: np.ndarray = field(init=False)
    C: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        """Assemble M, K and C and check the model can be computed with.

        Raises:
            ConfigError: a body not connected to the road, a rigid-body motion no link restrains,
                or stiffnesses too far apart for a well-conditioned stiffness matrix.
        """
        self.dof_names = [f"{b.name}.{c}" for b in self.bodies for c in b.coordinates]
        self.kinematics = Kinematics(self.dof_names, self.contacts, self.links, self.actuators)
        self.M = np.diag(
            [
                getattr(b, key)
                for b in self.bodies
                for key in ("mass_kg", "pitch_inertia_kg_m2", "roll_inertia_kg_m2")
                if getattr(b, key) is not None
            ]
        )
        self.K, self.C = self._stiffness_damping(self.links)
        self._check_connected()
        self.static_link_forces_n = self._static_forces()
        self._matrices_cache: dict[tuple, Matrices] = {}
        self.input_names = (
            [f"road.{c.name}.z" for c in self.contacts]
            + [f"road.{c.name}.vz" for c in self.contacts]
            + [f"actuator.{a.name}.force" for a in self.actuators]
        )
        self.state_names = (
            [f"{d}.pos" for d in self.dof_names]
            + [f"{d}.vel" for d in self.dof_names]
            + [n for a in self.actuators for n in a.state_names]
        )
        self.output_names = output_names_of(self)
        seen: set[str] = set()
        for name in self.output_names:
            if name in seen:
                raise ConfigError(
                    f"two parts of the model give the output '{name}': rename one",
                    source=self.source,
                    key=name.rsplit(".", 1)[0],
                )
            seen.add(name)

    @property
    def n_state(self) -> int:
        """Number of states: 2 per DOF, plus the actuators' dynamics."""
        return len(self.state_names)

    def _stiffness_damping(self, links: Sequence[Link]) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.dof_names)
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        for link in links:
            G, _ = self.kinematics.link_rows[self.links.index(link)]
            K += link.stiffness_n_m * np.outer(G, G)
            C += link.damping_n_s_m * np.outer(G, G)
        return K, C

    def _check_connected(self) -> None:
        """Every body must be tied, through links, to the road: else K is singular."""
        reached = set()
        frontier = {l.upper.body for l in self.links if l.lower.contact is not None}
        edges = [(l.lower.body, l.upper.body) for l in self.links if l.lower.body is not None]
        while frontier:
            reached |= frontier
            frontier = {
                b for a, c in edges for b in (a, c) if (a in reached or c in reached)
            } - reached
        for b in self.bodies:
            if b.name not in reached:
                raise ConfigError(
                    f"body '{b.name}' is not connected to the road through any chain of links",
                    source=self.source,
                    key=f"bodies.{b.name}",
                )
        eig = np.linalg.eigvalsh(self.K)
        if eig[0] <= 1e-9 * max(eig[-1], 1.0):
            # the geometry alone (every link 1 N/m) tells a motion no link restrains from
            # stiffnesses so far apart that the matrix is singular to round-off
            shape = sum(
                (np.outer(G, G) for G, _ in self.kinematics.link_rows), np.zeros_like(self.K)
            )
            geo = np.linalg.eigvalsh(shape)
            if geo[0] <= 1e-9 * max(geo[-1], 1.0):
                raise ConfigError(
                    "the links leave a rigid-body motion unrestrained (e.g. a pitch or roll DOF "
                    "with every link at the same point)",
                    source=self.source,
                    key="links",
                )
            soft = min(self.links, key=lambda link: link.stiffness_n_m)
            stiff = max(self.links, key=lambda link: link.stiffness_n_m)
            raise ConfigError(
                f"the stiffness matrix is ill-conditioned (smallest eigenvalue "
                f"{eig[0] / eig[-1]:.1e} of the largest, limit 1e-09): "
                f"links.{soft.name}.stiffness_n_m {soft.stiffness_n_m:g} "
                f"and links.{stiff.name}.stiffness_n_m {stiff.stiffness_n_m:g} N/m are too far "
                "apart to compute with",
                source=self.source,
                key="links",
            )

    # -- statics -------------------------------------------------------------------------------
    @property
    def gravity_force_n(self) -> np.ndarray:
        """Generalised gravity force (N on z DOFs, N m on rotations; CGs are body references)."""
        f = np.zeros(len(self.dof_names))
        for b in self.bodies:
            f[self.kinematics.dof_index[f"{b.name}.z"]] = -b.mass_kg * GRAVITY_M_S2
        return f

    def _static_forces(self) -> np.ndarray:
        """Compressive force in every link at static equilibrium on a flat road (N)."""
        q_static = np.linalg.solve(self.K, self.gravity_force_n)
        forces = []
        for link, (G, _) in zip(self.links, self.kinematics.link_rows):
            forces.append(-link.stiffness_n_m * float(G @ q_static))
        return np.array(forces)

    @property
    def static_deflection_m(self) -> np.ndarray:
        """Static displacement of every DOF from the unloaded position (m or rad)."""
        return np.linalg.solve(self.K, self.gravity_force_n)

    @property
    def total_weight_n(self) -> float:
        """The weight of every body together, N."""
        return sum(b.mass_kg for b in self.bodies) * GRAVITY_M_S2

    @property
    def tyre_links(self) -> list[Link]:
        """The links of kind ``tyre``, in model order."""
        return [l for l in self.links if l.kind == "tyre"]

    def static_tyre_load_n(self, link_name: str) -> float:
        """The compressive force in link ``link_name`` at static equilibrium, N."""
        return float(self.static_link_forces_n[[l.name for l in self.links].index(link_name)])

    # -- modes (nonlinear elements) -------------------------------------------------------------
    def mode_elements(self, *, tyre_lift_off: bool, bump_stops: bool) -> list[tuple[str, int, str]]:
        """The piecewise-linear elements active under these options: (kind, link index, side)."""
        elements = []
        for i, link in enumerate(self.links):
            if tyre_lift_off and link.kind == "tyre":
                elements.append(("lift_off", i, ""))
            if bump_stops and link.bump_stop is not None:
                elements.append(("stop", i, "compression"))
                elements.append(("stop", i, "rebound"))
        return elements

    def assemble(
        self,
        mode: tuple[tuple[tuple[str, int, str], bool], ...] = (),
        damping: tuple[tuple[int, float], ...] = (),
    ) -> Matrices:
        """Continuous state space for one mode: each element (lifted tyre / engaged stop) flag.

        x' = A x + B [u, 1];  y = C x + D [u, 1]. The last input column is a constant 1 that
        carries the force offsets of lifted tyres and engaged stops. ``damping`` = ((actuator
        index, c N s/m), ...) makes those actuators dampers of coefficient c (semi-active dampers
        over one sample): their force is -c * stroke rate and their force input has no effect.
        """
        key = (mode, damping)
        if key in self._matrices_cache:
            return self._matrices_cache[key]
        mats = assemble_matrices(self, mode, dict(damping))
        if not damping:  # continuous c: not kept (the plant keeps its own few)
            self._matrices_cache[key] = mats
        return mats

    # -- conveniences --------------------------------------------------------------------------
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The linear (all contacts on, no stops) continuous system (A, B, C, D) without bias."""
        m = self.assemble(())
        return m.A, m.B[:, :-1], m.C, m.D[:, :-1]

    def output_index(self, name: str) -> int:
        """The column of output ``name`` in :attr:`output_names`.

        Raises:
            ConfigError: no output of that name (the message says how to list them).
        """
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ConfigError(
                f"unknown plant output '{name}' (see `ride-sim model info {self.name} --outputs`)"
            ) from None

    def input_index(self, name: str) -> int:
        """The column of input ``name`` in :attr:`input_names`.

        Raises:
            ConfigError: no input of that name (the message lists them).
        """
        try:
            return self.input_names.index(name)
        except ValueError:
            raise ConfigError(
                f"unknown plant input '{name}' (inputs: {', '.join(self.input_names)})"
            ) from None

    @property
    def n_dof(self) -> int:
        """The number of mechanical DOFs (bodies' z, pitch and roll)."""
        return len(self.dof_names)

    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies (Hz) of the linear model: K phi = w^2 M phi, ascending."""
        import scipy.linalg

        w2 = scipy.linalg.eigh(self.K, self.M, eigvals_only=True)
        return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)

    def poles(self) -> list[tuple[float, float]]:
        """Modes as (undamped natural frequency |lambda| / 2 pi in Hz, damping ratio), ascending.

        A complex pair gives one entry; an overdamped mode gives its real poles, each as
        (|pole| / 2 pi, 1.0) so every entry reads as a frequency scale and a damping ratio.
        :meth:`modes` gives the poles themselves and the damped frequencies.
        """
        return sorted((m.undamped_hz, m.zeta) for m in self.modes())

    def modes(self) -> list[Mode]:
        """Every pole of the linear model (one entry per conjugate pair), ascending in |pole|."""
        A = self.state_space()[0]
        entries = []
        for lam in np.linalg.eigvals(A):
            if lam.imag < -1e-9 * abs(lam):
                continue
            if abs(lam.imag) <= 1e-9 * abs(lam):
                lam = complex(lam.real, 0.0)
            entries.append(Mode(complex(lam)))
        return sorted(entries, key=lambda m: (abs(m.pole), m.pole.imag))

    def segment_bodies(self) -> list[Body]:
        """Bodies whose vertical acceleration ride comfort is judged on (seat and human)."""
        return [b for b in self.bodies if b.group in ("seat", "human")]

    def human_bodies(self) -> list[Body]:
        """The bodies of group ``human``."""
        return [b for b in self.bodies if b.group == "human"]
