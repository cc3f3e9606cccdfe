"""Fast simulation of a linear closed loop as one discrete LTI system.

A linear plant under a linear controller (no force or rate limit reached, no nonlinear option)
is itself a discrete LTI system. Its state is [plant x, controller x_c, commands in flight], its
input the road (z and dz/dt per contact) and its outputs the plant outputs. Instead of a Python
loop per sample, the system is diagonalised (A = V diag(lambda) V^-1) and every mode is one
first-order recursion z[k+1] = lambda z[k] + b[k], run in C by scipy's filters (``lfilter``
for a real mode, ``sosfilt`` for one of each complex-conjugate pair, counted twice). The
result equals the per-step loop of :mod:`ride_sim.engine` to round-off (a test checks 1e-9).

The timing is the engine's: the command computed from the measurement at step k acts at step
k + delay (delay >= 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg
import scipy.signal

from .model import Model
from .plant import discretise

#: Products in simulate() are split in blocks of at most this many multiply-adds, OpenBLAS's
#: threshold (65536 x 4) below which it computes on the calling thread. Measured on the 2-core
#: machine: with its worker thread woken for the one large product of every call (and spinning
#: after it), a single 10 s run took 2-16 ms from one call to the next; in blocks, 1.4-4 ms.
_ONE_THREAD_MNK = 1 << 18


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
        CV = self.C[rows] @ self._basis
        D = self.D[rows]
        if self._pairs is not None:
            return self._simulate_diagonal(flat, CV, D, chunk).reshape(*batch_shape, n_samples, rows.size)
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

    def _simulate_diagonal(self, flat: np.ndarray, CV: np.ndarray, D: np.ndarray, chunk: int) -> np.ndarray:
        """The diagonal case in real arithmetic where it can be, the outputs as one product (in blocks).

        A is real, so its complex modes come in conjugate pairs whose contributions to y are
        conjugates: one of each pair is filtered and counted twice (2 Re), a real mode is filtered
        in real arithmetic. The features [inputs, real modes, Re and Im of the paired modes] are
        rows of one array (each row contiguous, so lfilter reads and writes it in place); the
        outputs are that array, transposed, times one weight matrix, a product that BLAS does
        without copying (einsum over complex operands was 80 % of the time before), in blocks
        small enough to stay on the calling thread (``_ONE_THREAD_MNK``).
        """
        real_idx, pair_idx = self._pairs
        lam = self.eigenvalues
        nr, npair = real_idx.size, pair_idx.size
        n_batch, n_samples, m = flat.shape
        B_real = self._modal_B[real_idx].real
        B_pair = self._modal_B[pair_idx]
        # y = D u + C_r z_r + 2 Re(C_p z_p) = W^T [u; z_r; Re z_p; Im z_p]
        W = np.vstack([D.T, CV[:, real_idx].real.T, 2.0 * CV[:, pair_idx].real.T, -2.0 * CV[:, pair_idx].imag.T])
        result = np.empty((n_batch, n_samples, CV.shape[0]))
        b = np.array([0.0, 1.0])
        for start in range(0, n_batch, chunk):
            block = flat[start:start + chunk]  # (nb, N, m)
            nb = block.shape[0]
            Z = np.empty((m + nr + 2 * npair, nb, n_samples))
            Z[:m] = block.transpose(2, 0, 1)
            u = Z[:m].reshape(m, nb * n_samples)
            if nr:
                drive = _product(B_real, u).reshape(nr, nb, n_samples)
                for j, i in enumerate(real_idx):
                    Z[m + j] = scipy.signal.lfilter(b, np.array([1.0, -lam[i].real]), drive[j], axis=-1)
            if npair:
                drive = _product(B_pair, u.astype(complex)).reshape(npair, nb, n_samples)
                for j, i in enumerate(pair_idx):
                    # the same first-order recursion as lfilter(b, [1, -lam]) (a section with
                    # b = [0, 1, 0], a = [1, -lam, 0]); sosfilt's complex loop is 1.7x faster
                    sos = np.array([[0.0, 1.0, 0.0, 1.0, -lam[i], 0.0]], dtype=complex)
                    z = scipy.signal.sosfilt(sos, drive[j], axis=-1)
                    Z[m + nr + j] = z.real
                    Z[m + nr + npair + j] = z.imag
            features = Z.reshape(Z.shape[0], nb * n_samples)
            out = result[start:start + nb].reshape(nb * n_samples, -1)
            step = max(1, _ONE_THREAD_MNK // (W.shape[0] * W.shape[1]))
            for r0 in range(0, nb * n_samples, step):
                np.matmul(features[:, r0:r0 + step].T, W, out=out[r0:r0 + step])
        return result


def _product(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """A @ X for a small A and a wide X, in column blocks that OpenBLAS runs on the calling thread."""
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
