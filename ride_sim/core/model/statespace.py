"""The continuous state space of an assembled model, one mode at a time.

x' = A x + B [u, 1];  y = C x + D [u, 1]: states [q, dq/dt, actuator states], inputs u = road
displacements (m), road velocities (m/s) and actuator forces (N), and a last constant-1 column
that carries the force offsets of lifted tyres and engaged bump stops. A mode is which of those
piecewise-linear elements are active (:meth:`ride_sim.core.model.assembly.Model.mode_elements`).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ride_sim.core.model.schema import Matrices

#: what the functions take: an assembled ride_sim.core.model.assembly.Model (not imported here:
#: the assembly imports this module)
AssembledModel = Any


def assemble_matrices(model: AssembledModel, mode: tuple, damping: dict[int, float]) -> Matrices:
    """Continuous state space of ``model`` in one mode (see :meth:`Model.assemble`).

    Args:
        model: The assembled model.
        mode: ((element, on), ...) of :meth:`Model.mode_elements`: lifted tyres, engaged stops.
        damping: {actuator index: c, N s/m}: those actuators act as dampers of coefficient c.

    Returns:
        A, B (inputs, then a bias column), C, D (columns as B).
    """
    kin = model.kinematics
    n = len(model.dof_names)
    nc = len(model.contacts)
    na = len(model.actuators)
    nu = 2 * nc + na
    lifted = {i for (kind, i, _), on in mode if on and kind == "lift_off"}
    stops = [(i, side) for (kind, i, side), on in mode if on and kind == "stop"]

    K = np.zeros((n, n))
    C = np.zeros((n, n))
    Kr = np.zeros((n, nc))  # generalised force per unit road displacement
    Cr = np.zeros((n, nc))
    bias = np.zeros(n)
    for i, (link, (G, E)) in enumerate(zip(model.links, kin.link_rows)):
        if i in lifted:
            # A lifted tyre carries no force: its dynamic force is minus the static load.
            bias -= G * model.static_link_forces_n[i]
            continue
        K += link.stiffness_n_m * np.outer(G, G)
        C += link.damping_n_s_m * np.outer(G, G)
        # deflection = G q - E r (the road lifts the lower end)
        Kr -= link.stiffness_n_m * np.outer(G, E)
        Cr -= link.damping_n_s_m * np.outer(G, E)
    for i, side in stops:
        link = model.links[i]
        G, E = kin.link_rows[i]
        stop = link.bump_stop
        clearance = (
            -stop.compression_clearance_m if side == "compression" else stop.rebound_clearance_m
        )
        # extra force on the upper end: -k_stop * (deflection - clearance)
        K += stop.stiffness_n_m * np.outer(G, G)
        Kr -= stop.stiffness_n_m * np.outer(G, E)
        bias += stop.stiffness_n_m * clearance * G
    Fa = np.array(kin.act_rows).T if na else np.zeros((n, 0))
    for j, c in damping.items():
        C += c * np.outer(kin.act_rows[j], kin.act_rows[j])
        Fa[:, j] = 0.0
    Minv = np.linalg.inv(model.M)

    ns = model.n_state
    A = np.zeros((ns, ns))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -Minv @ K
    A[n : 2 * n, n : 2 * n] = -Minv @ C
    B = np.zeros((ns, nu + 1))
    B[n : 2 * n, :nc] = -Minv @ Kr
    B[n : 2 * n, nc : 2 * nc] = -Minv @ Cr
    B[n : 2 * n, nu] = Minv @ bias
    row = 2 * n
    for j, act in enumerate(model.actuators):
        fa = Minv @ Fa[:, j]
        dyn = act.dynamics
        if dyn is None:  # the commanded force acts at once
            B[n : 2 * n, 2 * nc + j] = fa
            continue
        A[n : 2 * n, row] = fa  # the applied force is the state
        if dyn.order == 1:
            A[row, row] = -1.0 / dyn.time_constant_s
            B[row, 2 * nc + j] = 1.0 / dyn.time_constant_s
        else:
            w = 2.0 * math.pi * dyn.bandwidth_hz
            A[row, row + 1] = 1.0
            A[row + 1, row] = -w * w
            A[row + 1, row + 1] = -2.0 * dyn.damping_ratio * w
            B[row + 1, 2 * nc + j] = w * w
        row += dyn.order
    Cm, Dm = output_matrices(model, A, B, lifted, stops, damping)
    return Matrices(A, B, Cm, Dm)


def output_names_of(model: AssembledModel) -> list[str]:
    """Every output name of ``model``, in the order of the rows of C and D."""
    names = []
    for d in model.dof_names:
        names += [f"{d}.pos", f"{d}.vel", f"{d}.acc"]
    for p in model.point_outputs:
        names += [f"{p}.pos", f"{p}.vel", f"{p}.acc"]
    for link in model.links:
        names += [f"{link.name}.deflection", f"{link.name}.deflection_rate", f"{link.name}.force"]
        if link.kind == "tyre":
            names.append(f"{link.name}.load_ratio")
    for a in model.actuators:
        names += [
            f"actuator.{a.name}.force",
            f"actuator.{a.name}.stroke",
            f"actuator.{a.name}.stroke_rate",
        ]
        if a.dynamics is not None:
            names.append(f"actuator.{a.name}.command")
            if a.dynamics.order == 2:
                names.append(f"actuator.{a.name}.force_rate")
    return names


def output_matrices(
    model: AssembledModel,
    A: np.ndarray,
    B: np.ndarray,
    lifted: set,
    stops: list,
    damping: Mapping[int, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """C and D of every output of ``model`` for the state space (A, B) of one mode.

    Rows in :attr:`Model.output_names` order; the mode is ``lifted`` tyres, engaged ``stops``
    and ``damping`` as in :func:`assemble_matrices`.
    """
    damping = damping or {}
    kin = model.kinematics
    n = len(model.dof_names)
    nc = len(model.contacts)
    nu = B.shape[1]
    ns = A.shape[0]
    rows_C: list[np.ndarray] = []
    rows_D: list[np.ndarray] = []

    def add(c: np.ndarray, d: np.ndarray | None = None) -> None:
        if c.size < ns:  # rows written on [q, dq/dt]: no weight on the actuator states
            c = np.concatenate([c, np.zeros(ns - c.size)])
        rows_C.append(c)
        rows_D.append(np.zeros(nu) if d is None else d)

    def point_rows(J: np.ndarray) -> None:
        z = np.zeros(2 * n)
        z[:n] = J
        v = np.zeros(2 * n)
        v[n:] = J
        add(z)
        add(v)
        add(J @ A[n : 2 * n], J @ B[n : 2 * n])

    for i in range(n):
        J = np.zeros(n)
        J[i] = 1.0
        point_rows(J)
    for point in model.point_outputs.values():
        point_rows(kin.jac(point))
    for i, (link, (G, E)) in enumerate(zip(model.links, kin.link_rows)):
        defl_c = np.concatenate([G, np.zeros(n)])
        defl_d = np.zeros(nu)
        defl_d[:nc] = -E
        rate_c = np.concatenate([np.zeros(n), G])
        rate_d = np.zeros(nu)
        rate_d[nc : 2 * nc] = -E
        add(defl_c, defl_d)
        add(rate_c, rate_d)
        if i in lifted:
            force_c = np.zeros(2 * n)
            force_d = np.zeros(nu)
            force_d[-1] = -model.static_link_forces_n[i]
        else:
            force_c = -(link.stiffness_n_m * defl_c + link.damping_n_s_m * rate_c)
            force_d = -(link.stiffness_n_m * defl_d + link.damping_n_s_m * rate_d)
        add(force_c, force_d)
        if link.kind == "tyre":
            add(force_c / model.static_link_forces_n[i], force_d / model.static_link_forces_n[i])
    row = 2 * n
    for j, (G, act) in enumerate(zip(kin.act_rows, model.actuators)):
        d = np.zeros(nu)
        d[2 * nc + j] = 1.0
        if j in damping:
            add(-damping[j] * np.concatenate([np.zeros(n), G]))  # -c * stroke rate
        elif act.dynamics is None:
            add(np.zeros(2 * n), d)
        else:
            force = np.zeros(ns)
            force[row] = 1.0
            add(force)  # the applied force, a state
        add(np.concatenate([G, np.zeros(n)]))
        add(np.concatenate([np.zeros(n), G]))
        if act.dynamics is not None:
            add(np.zeros(ns), d)  # the command
            if act.dynamics.order == 2:
                rate = np.zeros(ns)
                rate[row + 1] = 1.0
                add(rate)
            row += act.dynamics.order
    return np.array(rows_C), np.array(rows_D)


def output_names_doc() -> str:
    """How output names are formed (for the README and ``--help``)."""
    return (
        "<body>.z|pitch|roll.pos|vel|acc  displacement (m, rad), velocity, absolute acceleration "
        "of every DOF; <point>.pos|vel|acc  named points; <link>.deflection|deflection_rate  upper "
        "minus lower end (m, m/s; extension positive); <link>.force  dynamic compressive force "
        "(N); <tyre>.load_ratio  dynamic tyre force / static load; "
        "actuator.<name>.force|stroke|stroke_rate"
    )
