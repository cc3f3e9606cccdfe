"""The discrete plant: exact zero-order-hold stepping of a model at a fixed rate.

``Plant.step(u)`` takes the input vector (road displacement m and velocity m/s per contact, then
actuator force commands N, in ``model.input_names`` order) held constant over one sample,
returns the outputs at the start of the step (``model.output_names`` order, SI units) and
advances the state by one sample. The linear model is stepped with the exact ZOH matrices, so a
linear run has no integration error beyond the input hold itself.

Commanded forces are limited to each actuator's force and slew-rate limits before they act
(``applied_forces``; limited samples are counted). A semi-active damper gives only F = -c v,
c_min <= c <= c_max, following the command through its response time; commands it cannot give
are clipped and counted (``semi_active_clipped``). Optional nonlinearities (off by default):
``tyre_lift_off`` and ``bump_stops``; a step whose mode changes is re-done in ``substeps``
sub-steps. The equations: docs/MODELS.md, "How the plant steps".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.linalg

from ride_sim.core.model import Model


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of dx/dt = A x + B u over ``dt`` seconds.

    Returns:
        (Ad, Bd): Ad = e^{A dt} (n, n), Bd = int_0^dt e^{A s} ds B (n, m).
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


class DampedDiscretisation:
    """[Ad Bd] of one mode and step size as a function of the semi-active dampers' coefficients.

    With dampers of coefficients c_i held over a sample, A = A0 + sum c_i dA_i, and [Ad Bd] needs a
    matrix exponential for every new c. But [Ad Bd](c) is an entire function of c, smooth over
    c_min..c_max, so its Chebyshev interpolant converges geometrically. This one samples the exact
    discretisation at K Chebyshev points of the first kind per damper (a tensor grid for two
    dampers), doubling K from 8 until the interpolant equals the exact matrices at check points
    between the nodes to ``tol`` (per column, relative to the column's largest entry; 1e-13, a few
    hundred units of round-off), and then evaluates it (T_j(x) = cos(j arccos x), one
    matrix-vector product). When K reaches its limit first (32 for one damper, 16 for two; more
    dampers are not interpolated), ``ok`` is False and the plant keeps the exact exponential per
    step. The cost of the exponential it saves: bench/DESIGN_NOTES.md, "ride_sim.core.plant: the
    cost of a damper's discretisation".
    """

    TOL = 1e-13

    def __init__(
        self,
        exact: "Callable[[Sequence[float]], np.ndarray]",
        bounds: "Sequence[tuple[float, float]]",
    ):
        self.lo = np.array([b[0] for b in bounds], dtype=float)
        self.hi = np.array([b[1] for b in bounds], dtype=float)
        self.dims = len(bounds)
        self.ok = False
        self.nodes = 0
        self.max_error = float("inf")
        if self.dims not in (1, 2) or not np.all(self.hi > self.lo):
            return
        limit = 32 if self.dims == 1 else 16
        self._orders = np.arange(limit, dtype=float)
        k = 8
        while k <= limit:
            self.coefficients = self._fit(exact, k)
            self._shape = self.coefficients.shape[self.dims :]
            self._flat = np.ascontiguousarray(self.coefficients.reshape(k**self.dims, -1))
            self.nodes = k
            self.max_error = self._check(exact, k)
            if self.max_error <= self.TOL:
                self.ok = True
                return
            k *= 2

    def _from_unit(self, x: np.ndarray) -> np.ndarray:
        return 0.5 * (self.hi + self.lo) + 0.5 * (self.hi - self.lo) * x

    def _fit(self, exact, k: int) -> np.ndarray:
        theta = np.pi * (np.arange(k) + 0.5) / k
        x = np.cos(theta)
        # cos(j theta_i) = T_j(x_i); coefficient j = (2 - [j == 0]) / k * sum_i f(x_i) T_j(x_i)
        basis = np.cos(np.outer(np.arange(k), theta)) * (2.0 / k)
        basis[0] *= 0.5
        if self.dims == 1:
            values = np.array([exact(self._from_unit(np.array([xi]))) for xi in x])
            return np.tensordot(basis, values, axes=1)
        values = np.array([[exact(self._from_unit(np.array([xi, yi]))) for yi in x] for xi in x])
        return np.einsum("ai,bj,ij...->ab...", basis, basis, values)

    def _check(self, exact, k: int) -> float:
        # between the nodes (where an interpolant is worst), and the ends of the range
        x = np.concatenate([[-1.0, 1.0], np.cos(np.pi * np.arange(1, k) / k)])
        if self.dims == 1:
            points = [np.array([xi]) for xi in x]
        else:
            rng = np.random.default_rng(k)  # fixed points: the same plant always gets the same fit
            points = [np.array(p) for p in zip(rng.choice(x, 24), rng.choice(x, 24))]
        worst = 0.0
        for unit in points:
            want = exact(self._from_unit(unit))
            got = self._evaluate_unit(unit)
            scale = np.maximum(np.abs(want).max(axis=0), np.finfo(float).tiny)
            worst = max(worst, float((np.abs(got - want) / scale).max()))
        return worst

    def _chebyshev(self, x: float, k: int) -> np.ndarray:
        """T_0(x) .. T_{k-1}(x) = cos(j arccos x), |x| <= 1."""
        return np.cos(self._orders[:k] * np.arccos(x))

    def _evaluate_unit(self, unit: np.ndarray) -> np.ndarray:
        k = self.nodes
        weights = self._chebyshev(float(unit[0]), k)
        if self.dims == 2:
            weights = np.outer(weights, self._chebyshev(float(unit[1]), k)).ravel()
        return (weights @ self._flat).reshape(self._shape)

    def covers(self, c: Sequence[float]) -> bool:
        """Whether ``c`` lies in the fitted range (to a relative 1e-12: round-off at its ends)."""
        for value, lo, hi in zip(c, self.lo, self.hi):
            slack = 1e-12 * (hi - lo)
            if not lo - slack <= value <= hi + slack:
                return False
        return True

    def __call__(self, c: Sequence[float]) -> np.ndarray:
        """[Ad Bd] at the coefficients ``c`` (one per damper, within the range: :meth:`covers`)."""
        unit = [
            min(1.0, max(-1.0, (2.0 * v - (hi + lo)) / (hi - lo)))
            for v, lo, hi in zip(c, self.lo, self.hi)
        ]
        return self._evaluate_unit(np.array(unit))


@dataclass
class PlantSnapshot:
    """Everything needed to resume a plant exactly (state, step count, actuator memory)."""

    state: np.ndarray
    step: int
    applied_forces: np.ndarray
    mode: tuple
    damper_c: tuple = ()  # semi-active dampers: (c now, c commanded) per damper


class Plant:
    """A model stepped at ``rate_hz`` (see the module docstring).

    Args:
        model: the assembled model.
        rate_hz: the loop rate in Hz (positive).
        tyre_lift_off: a tyre cannot pull on the road (its link is removed while it would).
        bump_stops: links with a ``bump_stop`` get a stiff extra spring beyond their clearances.
        substeps: sub-steps of a step whose mode changes, which locate the event to dt / substeps.

    Raises:
        ValueError: ``rate_hz`` is not positive.
    """

    def __init__(
        self,
        model: Model,
        rate_hz: float,
        *,
        tyre_lift_off: bool = False,
        bump_stops: bool = False,
        substeps: int = 32,
    ):
        if not rate_hz > 0:
            raise ValueError("rate_hz must be positive")
        self.model = model
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.substeps = int(substeps)
        self.tyre_lift_off = tyre_lift_off
        self.bump_stops = bump_stops
        nx = model.n_state  # [q, dq/dt] and the actuators' force states (dynamics)
        self.n_state = nx
        self.n_input = len(model.input_names)
        self.n_output = len(model.output_names)
        nc = len(model.contacts)
        self._force_slice = slice(2 * nc, self.n_input)
        self.force_limit_n = np.array([a.force_limit_n for a in model.actuators])
        self.rate_limit_n_s = np.array([a.rate_limit_n_s for a in model.actuators])
        # z = [x, u, 1]: one vector, so each step is two matrix-vector products.
        self._z = np.zeros(nx + self.n_input + 1)
        self._z[-1] = 1.0
        self._x = self._z[:nx]
        self._u = self._z[nx : nx + self.n_input]
        self._forces = self._z[nx : nx + self.n_input][self._force_slice]
        self._x_next = np.zeros(nx)
        self._y = np.zeros(self.n_output)
        self._previous_forces = np.zeros(len(model.actuators))
        # as Python floats, for _limited: the largest force change in one sample, and |F|'s limit
        self._rate_steps_n = (self.rate_limit_n_s * self.dt).tolist()
        self._force_limits_n = self.force_limit_n.tolist()
        self._x_start = np.zeros(nx)
        self._elements = model.mode_elements(tyre_lift_off=tyre_lift_off, bump_stops=bump_stops)
        self._discrete_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._damper_parts: dict[tuple, tuple] = {}
        self._damped_fits: dict[tuple, DampedDiscretisation | None] = {}
        self._guards = self._guard_matrix() if self._elements else None
        self._guard_values = np.zeros(len(self._elements))
        self.linear_mode: tuple = tuple(False for _ in self._elements)
        self.mode: tuple = self.linear_mode
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)
        self.steps = 0
        self.limited_samples = 0
        self.mode_changes = 0
        # semi-active dampers: (actuator index, SemiActive); their stroke-rate rows act on z
        self._semi = [
            (j, a.semi_active) for j, a in enumerate(model.actuators) if a.semi_active is not None
        ]
        self._damping: tuple = ()
        self._acted = np.zeros(len(model.actuators))
        self.semi_active_clipped = 0
        if self._semi:
            rows = [
                model.output_index(f"actuator.{model.actuators[j].name}.stroke_rate")
                for j, _ in self._semi
            ]
            self._stroke_rows = self._output_matrix[rows].copy()
            self._c_now = np.array([sa.c_min_n_s_m for _, sa in self._semi])
            self._c_cmd = self._c_now.copy()
            self._c_decay = np.array(
                [
                    np.exp(-self.dt / sa.response_time_s) if sa.response_time_s > 0 else 0.0
                    for _, sa in self._semi
                ]
            )
            self._damping = tuple((j, float(c)) for (j, _), c in zip(self._semi, self._c_now))

    # -- matrices ------------------------------------------------------------------------------
    def _mode_key(self, mode: tuple) -> tuple:
        return tuple((element, on) for element, on in zip(self._elements, mode) if on)

    def _mode_matrices(
        self, mode: tuple, dt: float, damping: tuple = ()
    ) -> tuple[np.ndarray, np.ndarray]:
        """[Ad Bd] and [C D] acting on z = [x, u, 1] for one mode, step size and damper setting.

        ``damping`` holds (actuator index, coefficient N s/m) of the semi-active dampers.
        """
        if damping:
            fitted = self._damped_fit(mode, dt)
            c = [value for _, value in damping]
            if fitted is not None and fitted.covers(c):
                mats = self._continuous(mode, damping)  # C is affine in c: exact from its parts
                return fitted(c), np.hstack([mats.C, mats.D])
        key = (mode, dt, damping)
        if key not in self._discrete_cache:
            if (
                damping and len(self._discrete_cache) > 256
            ):  # continuous c: keep the mode matrices only
                for k in [k for k in self._discrete_cache if k[2]]:
                    del self._discrete_cache[k]
            mats = self._continuous(mode, damping)
            Ad, Bd = discretise(mats.A, mats.B, dt)
            step = np.ascontiguousarray(np.hstack([Ad, Bd]))
            out = np.ascontiguousarray(np.hstack([mats.C, mats.D]))
            self._discrete_cache[key] = (step, out)
        return self._discrete_cache[key]

    def _damped_fit(self, mode: tuple, dt: float) -> DampedDiscretisation | None:
        """The interpolated discretisation of ``mode`` at ``dt`` (built on first use), or None."""
        key = (mode, dt)
        if key not in self._damped_fits:
            bounds = [(sa.c_min_n_s_m, sa.c_max_n_s_m) for _, sa in self._semi]
            joints = [j for j, _ in self._semi]

            def exact(c: Sequence[float]) -> np.ndarray:
                mats = self._continuous(mode, tuple(zip(joints, (float(v) for v in c))))
                return np.hstack(discretise(mats.A, mats.B, dt))

            fit = DampedDiscretisation(exact, bounds)
            self._damped_fits[key] = fit if fit.ok else None
        return self._damped_fits[key]

    def _continuous(self, mode: tuple, damping: tuple):
        """The model's continuous matrices for one mode and damper setting.

        With dampers, A, B, C, D are affine in each c, so they are c = 0 plus c times the change per
        unit c (both assembled once per mode).
        """
        key = self._mode_key(mode)
        if not damping:
            return self.model.assemble(key)
        parts = self._damper_parts.get(mode)
        if parts is None:
            zero = self.model.assemble(key, tuple((j, 0.0) for j, _ in damping))
            units = []
            for j, _ in damping:
                one = self.model.assemble(
                    key, tuple((i, 1.0 if i == j else 0.0) for i, _ in damping)
                )
                units.append((one.A - zero.A, one.C - zero.C))
            parts = self._damper_parts[mode] = (zero, units)
        zero, units = parts
        A, C = zero.A.copy(), zero.C.copy()
        for (_, c), (dA, dC) in zip(damping, units):
            A += c * dA
            C += c * dC
        return type(zero)(A, zero.B, C, zero.D)

    def _guard_matrix(self) -> np.ndarray:
        """Rows g(z) = H z; element i is active (lifted / engaged) while g_i > 0."""
        base = self.model.assemble(())
        CD = np.hstack([base.C, base.D])
        names = self.model.output_names
        rows = []
        for kind, link_index, side in self._elements:
            link = self.model.links[link_index]
            if kind == "lift_off":
                row = -CD[names.index(f"{link.name}.force")].copy()
                row[-1] -= self.model.static_link_forces_n[link_index]  # -(static + dynamic)
            else:
                row = CD[names.index(f"{link.name}.deflection")].copy()
                if side == "compression":
                    row = -row
                    row[-1] -= link.bump_stop.compression_clearance_m
                else:
                    row[-1] -= link.bump_stop.rebound_clearance_m
            rows.append(row)
        return np.array(rows)

    def _mode_of(self, z: np.ndarray) -> tuple:
        np.dot(self._guards, z, out=self._guard_values)
        return tuple(bool(g > 0.0) for g in self._guard_values)

    # -- state ---------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state x = [q, dq/dt, actuator force states] (``model.state_names``), read-only."""
        view = self._x.view()
        view.flags.writeable = False
        return view

    @property
    def time_s(self) -> float:
        """Sim time in s: steps taken times dt."""
        return self.steps * self.dt

    @property
    def force_columns(self) -> slice:
        """The columns of the input vector that hold the actuator forces (after the road inputs)."""
        return self._force_slice

    @property
    def applied_forces(self) -> np.ndarray:
        """The commands after the force and slew-rate limits (what the actuators were told)."""
        return self._previous_forces.copy()

    @property
    def acted_forces(self) -> np.ndarray:
        """The force (N) each actuator gave at the last step's start.

        The limited command, or for a semi-active damper -c_k v_k; a view, overwritten by the next
        step.
        """
        return self._acted

    @property
    def damper_coefficients_n_s_m(self) -> np.ndarray:
        """The coefficient c (N s/m) of every semi-active damper during the last step.

        In the model's order of those actuators; empty without semi-active dampers.
        """
        return self._c_now.copy() if self._semi else np.zeros(0)

    def reset(self, state: np.ndarray | None = None) -> None:
        """Back to static equilibrium (or ``state``), step 0, actuators at zero force."""
        self._x[:] = 0.0 if state is None else state
        self._u[:] = 0.0
        self._previous_forces[:] = 0.0
        self.steps = 0
        self.limited_samples = 0
        self.mode_changes = 0
        self.semi_active_clipped = 0
        self._acted[:] = 0.0
        if self._semi:
            self._c_now[:] = [sa.c_min_n_s_m for _, sa in self._semi]
            self._c_cmd[:] = self._c_now
            self._damping = tuple((j, float(c)) for (j, _), c in zip(self._semi, self._c_now))
        self.mode = self._mode_of(self._z) if self._elements else self.linear_mode
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)

    def snapshot(self) -> PlantSnapshot:
        """Everything needed to resume this plant exactly (:meth:`restore`), as copies."""
        dampers = (self._c_now.copy(), self._c_cmd.copy()) if self._semi else ()
        return PlantSnapshot(
            self._x.copy(), self.steps, self._previous_forces.copy(), self.mode, dampers
        )

    def restore(self, snap: PlantSnapshot) -> None:
        """Resume exactly from ``snap``, a :meth:`snapshot` of this plant."""
        self._x[:] = snap.state
        self.steps = snap.step
        self._previous_forces[:] = snap.applied_forces
        self.mode = snap.mode
        if self._semi and snap.damper_c:
            self._c_now[:], self._c_cmd[:] = snap.damper_c
            self._damping = tuple((j, float(c)) for (j, _), c in zip(self._semi, self._c_now))
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)

    # -- stepping ------------------------------------------------------------------------------
    def _limited(self, values: list[float]) -> tuple[list[float], bool]:
        """Clamp commanded forces to each actuator's rate and force limits; report whether any was.

        The limits are taken from the forces of the previous sample. On Python floats, one actuator
        after the other: a model has a few actuators, and numpy's per-call overhead on arrays that
        small would dominate a co-simulation step's own work.

        Args:
            values: the commanded forces in N, in actuator order.

        Returns:
            (the limited forces, whether any was limited).
        """
        out, limited = [], False
        for f, previous, step, limit in zip(
            values, self._previous_forces.tolist(), self._rate_steps_n, self._force_limits_n
        ):
            lo = max(previous - step, -limit)
            hi = min(previous + step, limit)
            if f < lo or f > hi:
                f = min(max(f, lo), hi)
                limited = True
            out.append(f)
        return out, limited

    def _limit_forces(self) -> None:
        """Clamp the step's commanded forces (:meth:`_limited`), counting a limited sample."""
        forces = self._forces
        if not forces.size:
            return
        values, limited = self._limited(forces.tolist())
        if limited:
            forces[:] = values
            self.limited_samples += 1
        self._previous_forces[:] = values
        self._acted[:] = values

    def _realise_dampers(self, z: np.ndarray) -> None:
        """Each semi-active damper's c for this step from its command (see the module docstring)."""
        v = self._stroke_rows @ z
        clipped = False
        for i, (j, sa) in enumerate(self._semi):
            command = self._forces[j]
            if v[i] != 0.0:
                wanted = -command / v[i]
                c = min(max(wanted, sa.c_min_n_s_m), sa.c_max_n_s_m)
                if c != wanted:
                    # what it gives differs from the command by more than round-off
                    clipped = clipped or abs(command + c * v[i]) > 1e-9 * max(1.0, abs(command))
                self._c_cmd[i] = c
            elif command != 0.0:
                clipped = True  # no stroke rate: no force, whatever c
            a = self._c_decay[i]
            self._c_now[i] = self._c_cmd[i] + (self._c_now[i] - self._c_cmd[i]) * a
            self._acted[j] = -self._c_now[i] * v[i]
        if clipped:
            self.semi_active_clipped += 1
        self._damping = tuple((j, float(c)) for (j, _), c in zip(self._semi, self._c_now))

    @property
    def feedthrough(self) -> np.ndarray:
        """D of the linear model: outputs per unit input in the same sample (inputs order)."""
        return self.model.state_space()[3]

    def outputs(self, inputs: np.ndarray) -> np.ndarray:
        """The outputs at the step's start for ``inputs``, without stepping (a new array).

        The forces are limited as :meth:`step` would limit them, but nothing is counted or
        remembered: the loop without delay reads its sensors here before it commands.
        """
        z = self._z.copy()
        u = z[self.n_state : self.n_state + self.n_input]
        u[:] = inputs
        forces = u[self._force_slice]
        if forces.size:
            forces[:] = self._limited(forces.tolist())[0]
        mode = self._mode_of(z) if self._elements else self.mode
        return self._mode_matrices(mode, self.dt, self._damping)[1] @ z

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Apply ``inputs`` for one sample; return the outputs at the step's start.

        The returned array is the plant's own buffer, overwritten by the next step: copy it
        to keep it.
        """
        self._u[:] = inputs
        self._limit_forces()
        z = self._z
        if self._semi:
            self._realise_dampers(z)
            if not self._elements:
                self._step_matrix, self._output_matrix = self._mode_matrices(
                    self.mode, self.dt, self._damping
                )
        if self._elements:
            self._step_nonlinear(z)
        else:
            np.dot(self._output_matrix, z, out=self._y)
            np.dot(self._step_matrix, z, out=self._x_next)
            self._x[:] = self._x_next
        self.steps += 1
        return self._y

    def _step_nonlinear(self, z: np.ndarray) -> None:
        mode = self._mode_of(z)
        if mode != self.mode:
            self.mode_changes += 1
        step_matrix, output_matrix = self._mode_matrices(mode, self.dt, self._damping)
        np.dot(output_matrix, z, out=self._y)
        np.dot(step_matrix, z, out=self._x_next)
        self._x_start[:] = self._x
        self._x[:] = self._x_next
        end_mode = self._mode_of(z)
        if end_mode != mode:
            # An event inside the step: redo it in sub-steps, each in the mode of its start.
            self._x[:] = self._x_start
            sub_dt = self.dt / self.substeps
            for _ in range(self.substeps):
                sub_mode = self._mode_of(z)
                sub_step, _ = self._mode_matrices(sub_mode, sub_dt, self._damping)
                np.dot(sub_step, z, out=self._x_next)
                self._x[:] = self._x_next
            end_mode = self._mode_of(z)
        if end_mode != mode:
            self.mode_changes += 1
        self.mode = end_mode
