"""The plant's discrete matrices: exact zero-order-hold discretisation per mode, cached.

A mode is which of the optional nonlinear elements (lifted tyres, engaged bump stops) are on;
each mode is an affine system of its own (see :mod:`ride_sim.core.plant`). With semi-active
dampers the matrices also depend on the dampers' coefficients (:class:`DampedDiscretisation`).
"""

from __future__ import annotations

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


class ModeMatrices:
    """[Ad Bd] and [C D] on z = [x, u, 1] per mode, step size and damper setting, cached.

    The matrices are built on first use; the guards tell the mode of a z.

    Args:
        model: The model.
        tyre_lift_off: Whether a tyre may lift off the road (its link removed while it would pull).
        bump_stops: Whether links with a ``bump_stop`` get their stops.
        semi: The semi-active dampers: (actuator index, SemiActive) each.
    """

    def __init__(
        self, model: Model, *, tyre_lift_off: bool, bump_stops: bool, semi: Sequence[tuple]
    ):
        self.model = model
        self.tyre_lift_off = tyre_lift_off
        self.bump_stops = bump_stops
        self.semi = list(semi)
        self.elements = model.mode_elements(tyre_lift_off=tyre_lift_off, bump_stops=bump_stops)
        self._discrete_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._damper_parts: dict[tuple, tuple] = {}
        self._damped_fits: dict[tuple, DampedDiscretisation | None] = {}
        self._guards = self._guard_matrix() if self.elements else None
        self._guard_values = np.zeros(len(self.elements))
        #: every element off
        self.linear_mode: tuple = tuple(False for _ in self.elements)

    def key(self, mode: tuple) -> tuple:
        """The mode as the model assembles it: the elements that are on."""
        return tuple((element, on) for element, on in zip(self.elements, mode) if on)

    def matrices(
        self, mode: tuple, dt: float, damping: tuple = ()
    ) -> tuple[np.ndarray, np.ndarray]:
        """[Ad Bd] and [C D] acting on z = [x, u, 1] for one mode, step size and damper setting.

        ``damping`` holds (actuator index, coefficient N s/m) of the semi-active dampers.
        """
        if damping:
            fitted = self.damped_fit(mode, dt)
            c = [value for _, value in damping]
            if fitted is not None and fitted.covers(c):
                mats = self.continuous(mode, damping)  # C is affine in c: exact from its parts
                return fitted(c), np.hstack([mats.C, mats.D])
        key = (mode, dt, damping)
        if key not in self._discrete_cache:
            # continuous c: keep the mode matrices only
            if damping and len(self._discrete_cache) > 256:
                for k in [k for k in self._discrete_cache if k[2]]:
                    del self._discrete_cache[k]
            mats = self.continuous(mode, damping)
            Ad, Bd = discretise(mats.A, mats.B, dt)
            step = np.ascontiguousarray(np.hstack([Ad, Bd]))
            out = np.ascontiguousarray(np.hstack([mats.C, mats.D]))
            self._discrete_cache[key] = (step, out)
        return self._discrete_cache[key]

    def damped_fit(self, mode: tuple, dt: float) -> DampedDiscretisation | None:
        """The interpolated discretisation of ``mode`` at ``dt`` (built on first use), or None."""
        key = (mode, dt)
        if key not in self._damped_fits:
            bounds = [(sa.c_min_n_s_m, sa.c_max_n_s_m) for _, sa in self.semi]
            joints = [j for j, _ in self.semi]

            def exact(c: Sequence[float]) -> np.ndarray:
                mats = self.continuous(mode, tuple(zip(joints, (float(v) for v in c))))
                return np.hstack(discretise(mats.A, mats.B, dt))

            fit = DampedDiscretisation(exact, bounds)
            self._damped_fits[key] = fit if fit.ok else None
        return self._damped_fits[key]

    def continuous(self, mode: tuple, damping: tuple):
        """The model's continuous matrices for one mode and damper setting.

        With dampers, A, B, C, D are affine in each c, so they are c = 0 plus c times the change per
        unit c (both assembled once per mode).
        """
        key = self.key(mode)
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
        for kind, link_index, side in self.elements:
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

    def mode_of(self, z: np.ndarray) -> tuple:
        """The mode at z = [x, u, 1]: element i is active while its guard row gives > 0."""
        np.dot(self._guards, z, out=self._guard_values)
        return tuple(bool(g > 0.0) for g in self._guard_values)
