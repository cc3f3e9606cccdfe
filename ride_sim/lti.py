"""Fast simulation of a linear closed loop as one discrete LTI system.

A linear plant under a linear controller (no force or rate limit reached, no nonlinear option)
is itself a discrete LTI system. Its state is [plant x, controller x_c, commands in flight], its
input the road (z and dz/dt per contact) and its outputs the plant outputs. Instead of a Python
loop per sample, the system is diagonalised (A = V diag(lambda) V^-1) and every mode is one
first-order recursion z[k+1] = lambda z[k] + b[k], run in place by scipy's compiled ``sosfilt``
loop (real for a real mode, complex for one of each conjugate pair, counted twice). The
result equals the per-step loop of :mod:`ride_sim.engine` to round-off (a test checks 1e-9).

The timing is the engine's: the command computed from the measurement at step k acts at step
k + delay (delay >= 1).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg
import scipy.signal

from .model import Model
from .plant import discretise

#: Products in simulate() are split in blocks of at most this many multiply-adds, OpenBLAS's
#: threshold (65536 x 4) below which it computes on the calling thread. Measured on the 2-core
#: machine: a woken worker thread spins after the product and competes with the caller (and with
#: scipy's own OpenBLAS pool), and a single 10 s run took 2-16 ms from one call to the next; in
#: blocks, with real products only (a complex product woke the pool at any size), 0.9-1.3 ms.
_ONE_THREAD_MNK = 1 << 18
#: Work arrays up to this size are kept between calls (see _DiagonalPlan.workspace).
_KEEP_BYTES = 16 << 20


@dataclass
class DiscreteLTI:
    """x[k+1] = A x[k] + B u[k];  y[k] = C x[k] + D u[k], zero initial state."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        # Balance first (a diagonal similarity; states range from mm to kN): it lowers the
        # eigenvector condition number by orders of magnitude, and so the round-off.
        Ab, T = scipy.linalg.matrix_balance(self.A)
        lam, V = np.linalg.eig(Ab)
        self.eigenvalues = lam
        self.condition = float(np.linalg.cond(V))
        self._triangular = None
        if self.condition > 1e7:
            # Nearly defective (e.g. a delay chain): use the complex Schur form, whose unitary
            # basis is perfectly conditioned, and solve the triangular recursion mode by mode.
            Tu, Z = scipy.linalg.schur(Ab, output="complex")
            self._triangular = Tu
            V = Z
            self.eigenvalues = np.diag(Tu).copy()
            self.condition = 1.0
        self._basis = T @ V  # x = basis @ modal state
        self._modal_B = np.linalg.solve(V, np.linalg.solve(T, self.B).astype(complex))
        self._pairs = None if self._triangular is not None else _conjugate_pairs(self.eigenvalues)
        self._plans: dict = {}

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0

    def simulate(self, u: np.ndarray, outputs: Sequence[int] | None = None, chunk: int = 64) -> np.ndarray:
        """Outputs for inputs ``u`` shaped (..., n_samples, n_inputs) -> (..., n_samples, n_outputs).

        ``outputs`` selects output rows (all by default). Leading axes are a batch (road
        realisations); they are processed ``chunk`` at a time to bound memory.
        """
        u = np.asarray(u, dtype=float)
        batch_shape = u.shape[:-2]
        n_samples, n_in = u.shape[-2:]
        flat = u.reshape(-1, n_samples, n_in)
        rows = np.arange(self.C.shape[0]) if outputs is None else np.asarray(outputs, dtype=int)
        if self._pairs is not None:
            return self._simulate_diagonal(flat, None if outputs is None else rows, chunk).reshape(
                *batch_shape, n_samples, rows.size)
        CV = self.C[rows] @ self._basis
        D = self.D[rows]
        lam = self.eigenvalues
        result = np.empty((flat.shape[0], n_samples, rows.size))
        b = np.array([0.0, 1.0])
        for start in range(0, flat.shape[0], chunk):
            block = flat[start:start + chunk]  # (nb, N, m)
            drive = np.einsum("im,bkm->bik", self._modal_B, block)  # (nb, n, N) modal inputs
            modes = np.empty_like(drive)
            for i in reversed(range(lam.size)):
                if self._triangular is not None and i + 1 < lam.size:
                    # coupling to the later (already solved) modes of the triangular form
                    drive[:, i, :] += np.einsum("j,bjk->bk", self._triangular[i, i + 1:], modes[:, i + 1:, :])
                modes[:, i, :] = \
                    scipy.signal.lfilter(b, np.array([1.0, -lam[i]]), drive[:, i, :], axis=-1)
            y = np.einsum("oi,bik->bko", CV, modes).real
            y += np.einsum("om,bkm->bko", D, block)
            result[start:start + chunk] = y
        return result.reshape(*batch_shape, n_samples, rows.size)

    def _plan(self, rows: np.ndarray | None) -> "_DiagonalPlan":
        """The diagonal case's matrices for output ``rows`` (None: all), built once and kept."""
        key = None if rows is None else tuple(int(r) for r in rows)
        plan = self._plans.get(key)
        if plan is None:
            C = self.C if rows is None else self.C[np.asarray(rows, dtype=int)]
            D = self.D if rows is None else self.D[np.asarray(rows, dtype=int)]
            plan = _DiagonalPlan(self.eigenvalues, self._pairs, self._modal_B, C @ self._basis, D)
            if len(self._plans) < 16:
                self._plans[key] = plan
        return plan

    def _simulate_diagonal(self, flat: np.ndarray, rows: np.ndarray | None, chunk: int) -> np.ndarray:
        """The diagonal case in real arithmetic where it can be, the outputs as one product (in blocks).

        A is real, so its complex modes come in conjugate pairs whose contributions to y are
        conjugates: one of each pair is filtered and counted twice (2 Re), a real mode is filtered
        in real arithmetic. The features [inputs, real modes, Re and Im of the paired modes] are
        rows of one array (each row contiguous); the outputs are that array, transposed, times one
        weight matrix, a product that BLAS does without copying, in blocks small enough to stay on
        the calling thread (``_ONE_THREAD_MNK``).
        """
        plan = self._plan(rows)
        nr, npair = plan.n_real, plan.n_pair
        n_batch, n_samples, m = flat.shape
        W = plan.W
        result = np.empty((n_batch, n_samples, W.shape[1]))
        step = max(1, _ONE_THREAD_MNK // (W.shape[0] * W.shape[1]))
        for start in range(0, n_batch, chunk):
            block = flat[start:start + chunk]  # (nb, N, m)
            nb = block.shape[0]
            with _workspace(m + nr + 2 * npair, nr + 2 * npair, npair, nb, n_samples) as (Z, drive, P):
                Z[:m] = block.transpose(2, 0, 1)
                # modal drive of every mode, real and imaginary parts as real rows
                _product(plan.B_in, Z[:m].reshape(m, nb * n_samples), out=drive.reshape(-1, nb * n_samples))
                for j in range(nr):
                    Z[m + j] = drive[j]
                    _first_order(plan.sos_real[j], Z[m + j])
                if npair:
                    P.real = drive[nr:nr + npair]
                    P.imag = drive[nr + npair:]
                    for j in range(npair):
                        _first_order(plan.sos_pair[j], P[j])
                    Z[m + nr:m + nr + npair] = P.real
                    Z[m + nr + npair:] = P.imag
                features_T = Z.reshape(Z.shape[0], nb * n_samples).T
                out = result[start:start + nb].reshape(nb * n_samples, -1)
                for r0 in range(0, nb * n_samples, step):
                    np.matmul(features_T[r0:r0 + step], W, out=out[r0:r0 + step])
        return result


class _DiagonalPlan:
    """What _simulate_diagonal needs, computed once per system and output selection.

    y = W^T [u; z_r; Re z_p; Im z_p] with z_r the real modes and z_p one of each conjugate pair.
    """

    def __init__(self, lam: np.ndarray, pairs: tuple, modal_B: np.ndarray, CV: np.ndarray, D: np.ndarray):
        real_idx, pair_idx = pairs
        self.n_real, self.n_pair = real_idx.size, pair_idx.size
        self.W = np.ascontiguousarray(np.vstack([D.T, CV[:, real_idx].real.T, 2.0 * CV[:, pair_idx].real.T,
                                                 -2.0 * CV[:, pair_idx].imag.T]))
        # rows: real modes, Re of the paired modes, Im of the paired modes
        self.B_in = np.ascontiguousarray(np.vstack([modal_B[real_idx].real, modal_B[pair_idx].real,
                                                    modal_B[pair_idx].imag]))
        # z[k+1] = lam z[k] + drive[k] is the section b = [0, 1, 0], a = [1, -lam, 0]
        self.sos_real = [np.array([[0.0, 1.0, 0.0, 1.0, -lam[i].real, 0.0]]) for i in real_idx]
        self.sos_pair = [np.array([[0.0, 1.0, 0.0, 1.0, -lam[i], 0.0]], dtype=complex) for i in pair_idx]


_kept_workspace: tuple | None = None
_workspace_lock = threading.Lock()


@contextmanager
def _workspace(n_features: int, n_drive: int, n_pair: int, n_batch: int, n_samples: int):
    """(features Z, modal drive, paired modes P) for one block, reused from the previous call.

    A fresh array of a few MB costs a page fault per 4 kB page whenever the allocator has given
    the memory back to the system in between, which another large computation (scipy's lsim,
    say) makes it do: on the 2-core VM that was 1.4 ms of a 2.3 ms call. One set is kept, for
    single-realisation sizes (at most _KEEP_BYTES); a concurrent caller gets its own.
    """
    global _kept_workspace
    shapes = ((n_features, n_batch, n_samples), (n_drive, n_batch, n_samples), (n_pair, n_batch, n_samples))
    with _workspace_lock:
        kept, _kept_workspace = _kept_workspace, None
    if kept is not None and kept[0] == shapes:
        arrays = kept[1]
    else:
        arrays = (np.empty(shapes[0]), np.empty(shapes[1]), np.empty(shapes[2], dtype=complex))
    yield arrays
    if sum(x.nbytes for x in arrays) <= _KEEP_BYTES:
        _kept_workspace = (shapes, arrays)


def _first_order_public(sos: np.ndarray, x: np.ndarray) -> None:
    x[...] = scipy.signal.sosfilt(sos, x, axis=-1)


try:  # scipy's compiled loop behind sosfilt, in place, without sosfilt's per-call checks (~15 us)
    from scipy.signal._sosfilt import _sosfilt as _sosfilt_inplace

    def _first_order(sos: np.ndarray, x: np.ndarray) -> None:
        """x <- the first-order section ``sos`` applied along the last axis of x (2-D, C-contiguous), in place."""
        _sosfilt_inplace(sos, x, np.zeros((x.shape[0], 1, 2), dtype=x.dtype))

    _probe = np.array([[1.0, 2.0, 3.0]])
    _first_order(np.array([[0.0, 1.0, 0.0, 1.0, -0.5, 0.0]]), _probe)
    if not np.array_equal(_probe, [[0.0, 1.0, 2.5]]):
        raise ImportError("scipy's _sosfilt behaves differently")
except (ImportError, TypeError, ValueError):  # another scipy: the public function (same loop)
    _first_order = _first_order_public


def _product(A: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A @ X for a small A and a wide X, in column blocks that OpenBLAS runs on the calling thread."""
    if out is None:
        out = np.empty((A.shape[0], X.shape[1]), dtype=np.result_type(A, X))
    step = max(1, _ONE_THREAD_MNK // max(1, A.shape[0] * A.shape[1]))
    for c0 in range(0, X.shape[1], step):
        np.matmul(A, X[:, c0:c0 + step], out=out[:, c0:c0 + step])
    return out


def _conjugate_pairs(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(indices of real eigenvalues, index of the first of each conjugate pair), or None when the
    eigenvalues are not in LAPACK's real-matrix order (real, or pairs a + bi, a - bi adjacent)."""
    real_idx, pair_idx = [], []
    i = 0
    while i < lam.size:
        if lam[i].imag == 0.0:
            real_idx.append(i)
            i += 1
        elif i + 1 < lam.size and lam[i + 1] == np.conj(lam[i]):
            pair_idx.append(i)
            i += 2
        else:
            return None
    return np.array(real_idx, dtype=int), np.array(pair_idx, dtype=int)


def plant_discrete(model: Model, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linear plant's exact ZOH matrices (Ad, Bd, C, D) at ``rate_hz``."""
    A, B, C, D = model.state_space()
    Ad, Bd = discretise(A, B, 1.0 / rate_hz)
    return Ad, Bd, C, D


def closed_loop(model: Model, rate_hz: float, *, controller_ss: tuple | None = None,
                sensor_cols: Sequence[int] = (), actuator_cols: Sequence[int] = (),
                delay_steps: int = 1) -> DiscreteLTI:
    """The closed loop from road inputs [z per contact, dz/dt per contact] to all plant outputs.

    ``controller_ss`` = (Ac, Bc, Cc, Dc), discrete at the same rate, from the sensor values
    (plant outputs ``sensor_cols``) to the forces on inputs ``actuator_cols``. None means passive.
    """
    return DiscreteLTI(*assemble_closed_loop(plant_discrete(model, rate_hz), model, controller_ss=controller_ss,
                                             sensor_cols=sensor_cols, actuator_cols=actuator_cols,
                                             delay_steps=delay_steps))


def assemble_closed_loop(plant: tuple, model: Model, *, controller_ss: tuple | None = None,
                         sensor_cols: Sequence[int] = (), actuator_cols: Sequence[int] = (),
                         delay_steps: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the closed loop of the discrete plant (Ad, Bd, C, D) and a controller.

    State [x (plant), xc (controller), w_1 .. w_d (commands in flight, w_1 acting now)]:
        y_k       = C x_k + Dr r_k + Df w1_k,      s_k = y_k[sensor_cols]
        x_{k+1}   = Ad x_k + Br r_k + Bf w1_k
        xc_{k+1}  = Ac xc_k + Bc s_k
        w_j <- w_{j+1},  w_d <- Cc xc_k + Dc s_k
    """
    Ad, Bd, Cp, Dp = plant
    nx = Ad.shape[0]
    nc2 = 2 * len(model.contacts)
    Br, Dr = Bd[:, :nc2], Dp[:, :nc2]
    if controller_ss is None or len(actuator_cols) == 0:
        return Ad.copy(), Br.copy(), Cp.copy(), Dr.copy()
    if delay_steps < 1:
        raise ValueError("delay_steps must be >= 1")
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in controller_ss)
    na = len(actuator_cols)
    nxc = Ac.shape[0] if Ac.size else 0
    Bf, Df = Bd[:, list(actuator_cols)], Dp[:, list(actuator_cols)]
    S = np.zeros((len(sensor_cols), Cp.shape[0]))
    S[np.arange(len(sensor_cols)), list(sensor_cols)] = 1.0
    n = nx + nxc + na * delay_steps
    A = np.zeros((n, n))
    B = np.zeros((n, nc2))
    w1 = slice(nx + nxc, nx + nxc + na)
    Sx, Sr, Sw = S @ Cp, S @ Dr, S @ Df
    A[:nx, :nx] = Ad
    A[:nx, w1] = Bf
    B[:nx] = Br
    if nxc:
        A[nx:nx + nxc, :nx] = Bc @ Sx
        A[nx:nx + nxc, nx:nx + nxc] = Ac
        A[nx:nx + nxc, w1] = Bc @ Sw
        B[nx:nx + nxc] = Bc @ Sr
    for j in range(delay_steps - 1):  # shift register: w_j <- w_{j+1}
        dst = slice(nx + nxc + na * j, nx + nxc + na * (j + 1))
        src = slice(nx + nxc + na * (j + 1), nx + nxc + na * (j + 2))
        A[dst, src] = np.eye(na)
    newest = slice(nx + nxc + na * (delay_steps - 1), n)
    if nxc:
        A[newest, nx:nx + nxc] = Cc
    A[newest, :nx] += Dc @ Sx
    A[newest, w1] += Dc @ Sw
    B[newest] = Dc @ Sr
    C = np.zeros((Cp.shape[0], n))
    C[:, :nx] = Cp
    C[:, w1] = Df
    return A, B, C, Dr.copy()
