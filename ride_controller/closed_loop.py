"""The discrete closed loop as one LTI system: plant ZOH + actuator delay + linear controller.

It reproduces :func:`ride_sim.core.engine.simulate` sample for sample while no actuator limit is
reached (same timing: the command computed from the measurement of step k acts from step
k + delay), and is what the closed-loop eigenvalues, the stability check, Ziegler-Nichols and
the fast batched simulation of the tuner use.

State X_k = [x_k, xc_k, p1_k .. pd_k]: the plant state, the controller state and the commands
in flight (p1 acts at step k, pd at step k + d - 1). With road input r_k (z then dz/dt per
contact), the plant's ZOH matrices (Ad, Bd), outputs y = C x + D u, sensor rows S, and the
controller (Ac, Bc, Cc, Dc):

    y_k      = C x_k + Dr r_k + Df p1_k
    s_k      = S y_k
    x_{k+1}  = Ad x_k + Bdr r_k + Bdf p1_k
    xc_{k+1} = Ac xc_k + Bc s_k
    p_{j,k+1} = p_{j+1,k}  (j < d),   pd_{k+1} = c_k = Cc xc_k + Dc s_k

Without a controller (passive) X = x. Initial state: plant at static equilibrium, nothing in
flight, xc_0 from the controller's ``linear_initial_state(s_0)`` (its bumpless start).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model
from ride_sim.core.plant import discretise


@dataclass
class DiscretePlant:
    """The linear plant at one rate: x_{k+1} = Ad x_k + Bd u_k, y_k = C x_k + D u_k."""

    model: Model
    rate_hz: float
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def n_road(self) -> int:
        """The road inputs: z and dz/dt for every contact."""
        return 2 * len(self.model.contacts)


def discrete_plant(model: Model, rate_hz: float) -> DiscretePlant:
    """The model's exact ZOH plant at ``rate_hz`` (Ad, Bd, C, D in the model's orders)."""
    A, B, C, D = model.state_space()
    Ad, Bd = discretise(A, B, 1.0 / rate_hz)
    return DiscretePlant(model, float(rate_hz), Ad, Bd, C, D)


@dataclass
class ClosedLoop:
    """X_{k+1} = A X_k + B r_k;  y_k = Cy X_k + Dy r_k (every plant output, model order)."""

    plant: DiscretePlant
    A: np.ndarray
    B: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray
    n_plant: int
    n_controller: int
    delay_steps: int
    controller: Any = None
    _S_road: np.ndarray | None = None  # s_0 = _S_road r_0 (sensors at k = 0)

    @property
    def output_names(self) -> list[str]:
        """The plant outputs the loop's rows are, in order."""
        return self.plant.model.output_names

    def eigenvalues(self) -> np.ndarray:
        """The eigenvalues of the closed loop's A."""
        return np.linalg.eigvals(self.A)

    def spectral_radius(self) -> float:
        """The largest eigenvalue magnitude of A (stable below 1; 0 when empty)."""
        return float(np.max(np.abs(self.eigenvalues()))) if self.A.size else 0.0

    def initial_state(self, r0: np.ndarray) -> np.ndarray:
        """X_0 for first road samples r0, shape (n_road,) or (n_road, n_real)."""
        r0 = np.asarray(r0, dtype=float)
        X0 = np.zeros((self.A.shape[0],) + r0.shape[1:])
        if (
            self.n_controller
            and self.controller is not None
            and hasattr(self.controller, "linear_initial_state")
        ):
            s0 = self._S_road @ r0
            X0[self.n_plant : self.n_plant + self.n_controller] = (
                self.controller.linear_initial_state(s0)
            )
        return X0

    def simulate(
        self, road: np.ndarray, outputs: Sequence[str] | None = None, method: str = "auto"
    ) -> np.ndarray:
        """Outputs for road inputs ``road`` (n_real, n_road, n_t) or (n_road, n_t).

        Returns (n_real, n_outputs, n_t) (or (n_outputs, n_t) for a single realisation), the
        named ``outputs`` (default every plant output) in the order given. ``method``:
        ``"modal"`` runs the loop mode by mode in C (:class:`ride_sim.core.lti.DiscreteLTI`, zero
        initial state only), ``"loop"`` steps X_{k+1} = A X_k + B r_k for all realisations at
        once in numpy; ``"auto"`` takes modal unless the initial state is nonzero.
        """
        road = np.asarray(road, dtype=float)
        single = road.ndim == 2
        if single:
            road = road[np.newaxis]
        n_real, n_road, n_t = road.shape
        if n_road != self.B.shape[1]:
            raise ConfigError(
                f"road input has {n_road} rows, the model needs {self.B.shape[1]} "
                "(z then dz/dt for every contact)"
            )
        rows = (
            list(range(len(self.output_names)))
            if outputs is None
            else [self.plant.model.output_index(n) for n in outputs]
        )
        X0 = self.initial_state(road[:, :, 0].T)
        if method not in ("auto", "modal", "loop"):
            raise ConfigError(f"unknown method '{method}' (auto, modal, loop)", key="method")
        if method == "auto":
            method = "modal" if not np.any(X0) else "loop"
        if method == "modal":
            if np.any(X0):
                raise ConfigError(
                    "the modal method needs a zero initial state (use method='loop')", key="method"
                )
            y = self.lti().simulate(np.swapaxes(road, 1, 2), outputs=rows).transpose(0, 2, 1)
        else:
            y = self._simulate_loop(road, rows, X0)
        return y[0] if single else y

    def lti(self):
        """The loop as a :class:`ride_sim.core.lti.DiscreteLTI` (diagonalised once, cached)."""
        if getattr(self, "_lti", None) is None:
            from ride_sim.core.lti import DiscreteLTI

            self._lti = DiscreteLTI(self.A, self.B, self.Cy, self.Dy)
        return self._lti

    def _simulate_loop(self, road: np.ndarray, rows: list[int], X0: np.ndarray) -> np.ndarray:
        n_real, n_road, n_t = road.shape
        Cy = self.Cy[rows]
        Dy = self.Dy[rows]
        # Road forcing of every step at once: (n_t, N, n_real).
        forcing = np.einsum("ij,rjt->tir", self.B, road, optimize=True)
        N = self.A.shape[0]
        hist = np.empty((n_t, N, n_real))
        X = X0.copy()
        A = self.A
        nxt = np.empty_like(X)
        for k in range(n_t):
            hist[k] = X
            np.dot(A, X, out=nxt)
            nxt += forcing[k]
            X, nxt = nxt, X
        return np.einsum("oi,tir->rot", Cy, hist, optimize=True) + np.einsum(
            "oj,rjt->rot", Dy, road, optimize=True
        )


def build_closed_loop(
    plant: DiscretePlant | Model,
    controller: Any = None,
    *,
    rate_hz: float | None = None,
    actuator_delay_steps: int = 1,
) -> ClosedLoop:
    """The closed loop of a plant and a linear controller.

    Args:
        plant: a DiscretePlant, or a Model (then ``rate_hz`` is needed).
        controller: anything with ``linear_state_space``, ``sensor_names`` and ``actuator_names``;
            None or no actuators: passive.
        rate_hz: the loop rate in Hz, for a Model.
        actuator_delay_steps: samples from a measurement to its command acting.

    Raises:
        ConfigError: a Model without ``rate_hz``, a negative delay, a controller without an LTI
            form, or a zero delay with an algebraic loop.
    """
    if isinstance(plant, Model):
        if rate_hz is None:
            raise ConfigError("build_closed_loop needs rate_hz with a Model")
        plant = discrete_plant(plant, rate_hz)
    if actuator_delay_steps < 0:
        raise ConfigError(f"must be >= 0 (got {actuator_delay_steps})", key="actuator_delay_steps")
    model = plant.model
    nx = plant.Ad.shape[0]
    nr = plant.n_road
    Bdr, Dr = plant.Bd[:, :nr], plant.D[:, :nr]
    if controller is None or not getattr(controller, "actuator_names", ()):
        return ClosedLoop(
            plant,
            plant.Ad.copy(),
            Bdr.copy(),
            plant.C.copy(),
            Dr.copy(),
            nx,
            0,
            actuator_delay_steps,
            None,
            None,
        )
    if not hasattr(controller, "linear_state_space"):
        raise ConfigError(f"controller '{getattr(controller, 'name', controller)}' has no LTI form")
    from ride_sim.core.lti import assemble_closed_loop

    if actuator_delay_steps == 0:
        from ride_sim.core.engine import zero_delay_refusal

        reason = zero_delay_refusal(model, controller, plant.rate_hz)
        if reason is not None:
            raise ConfigError(reason, key="actuator_delay_steps")
    ss = controller.linear_state_space(1.0 / plant.rate_hz)
    f_cols = [model.input_index(f"actuator.{a}.force") for a in controller.actuator_names]
    s_rows = [model.output_index(n) for n in controller.sensor_names]
    A, B, Cy, Dy = assemble_closed_loop(
        (plant.Ad, plant.Bd, plant.C, plant.D),
        model,
        controller_ss=ss,
        sensor_cols=s_rows,
        actuator_cols=f_cols,
        delay_steps=actuator_delay_steps,
    )
    nc, d = np.atleast_2d(ss[0]).shape[0] if np.size(ss[0]) else 0, actuator_delay_steps
    Dsr = Dr[s_rows]
    return ClosedLoop(plant, A, B, Cy, Dy, nx, nc, d, controller, Dsr)


NEUTRAL_TOLERANCE = 1e-8


def stability(loop: ClosedLoop, neutral_allowed: int = 0) -> tuple[float, int]:
    """(spectral radius over the non-neutral modes, number of neutral modes).

    A neutral mode is an eigenvalue within NEUTRAL_TOLERANCE of exactly 1: a continuum of
    equilibria, not a growing motion. An integral term on a velocity (or acceleration)
    measurement makes one: any constant integrator force is held by a static deflection, at
    which the measured velocity is zero, so the integrator keeps its value. Up to
    ``neutral_allowed`` of them (one per integrating loop) are set aside; the rest count.
    """
    eig = loop.eigenvalues()
    if not eig.size:
        return 0.0, 0
    near_one = np.abs(eig - 1.0) < NEUTRAL_TOLERANCE
    order = np.argsort(np.abs(eig - 1.0))
    neutral = np.zeros(eig.size, dtype=bool)
    for i in order[:neutral_allowed]:
        if near_one[i]:
            neutral[i] = True
    rest = np.abs(eig[~neutral])
    return (float(rest.max()) if rest.size else 0.0), int(neutral.sum())


def integrating_loops(controller: Any) -> int:
    """How many loops of a controller integrate (their integrators may each add a neutral mode)."""
    loops = getattr(controller, "loops", None) or ()
    return sum(1 for lp in loops if getattr(getattr(lp, "gains", None), "i", 0.0) != 0.0)


def spectral_radius(
    model: Model, controller: Any, rate_hz: float, actuator_delay_steps: int = 1
) -> float:
    """The spectral radius of ``controller``'s closed loop on ``model`` at ``rate_hz``."""
    return build_closed_loop(
        model, controller, rate_hz=rate_hz, actuator_delay_steps=actuator_delay_steps
    ).spectral_radius()


def describe_controller(controller: Any) -> str:
    """The controller's own description, else its name, else its type's name."""
    if hasattr(controller, "describe"):
        return controller.describe()
    return getattr(controller, "name", type(controller).__name__)


def check_stable(
    loop: ClosedLoop, what: str | None = None, *, source: str | None = None, key: str | None = None
) -> float:
    """The spectral radius over the non-neutral modes (see :func:`stability`).

    Raises:
        ConfigError: it is >= 1; one line naming the gains.
    """
    rho, _ = stability(loop, integrating_loops(loop.controller))
    if not rho < 1.0:
        label = what or describe_controller(loop.controller)
        raise ConfigError(
            f"unstable closed loop with {label} on {loop.plant.model.name} at "
            f"{loop.plant.rate_hz:g} Hz, "
            f"delay {loop.delay_steps}: spectral radius {rho:.6f} >= 1; refused",
            source=source,
            key=key,
        )
    return rho
