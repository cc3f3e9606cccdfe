"""Fast simulation of a linear closed loop as one discrete LTI system.

A linear plant under a linear controller (no force or rate limit reached, no nonlinear option)
is itself a discrete LTI system: state [plant x, controller x_c, commands in flight], input the
road (z and dz/dt per contact, m and m/s), outputs the plant outputs (SI units).
:class:`DiscreteLTI` diagonalises it (or, when nearly defective, uses the complex Schur form)
and simulates a batch of inputs without a Python loop per sample; the result equals the per-step
loop of :mod:`ride_sim.core.engine` to round-off (tests check 1e-9).

The timing is the engine's: the command computed from the measurement at step k acts at step
k + delay (delay >= 0; 0 only without an algebraic loop, see
:func:`ride_sim.core.engine.zero_delay_refusal`). How the lifted form is computed and why its
block and BLAS sizes are what they are: bench/DESIGN_NOTES.md, "ride_sim.core.lti: the lifted
form and its work arrays".
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg

from ride_sim.core.model import Model
from ride_sim.core.plant import discretise

#: Products in simulate() are split in blocks of at most this many multiply-adds, OpenBLAS's
#: threshold (65536 x 4) below which it computes on the calling thread: a woken worker thread
#: spins after the product and competes with the caller (and with scipy's own OpenBLAS pool).
#: Only real products (a complex product wakes the pool at any size). Figures: bench/DESIGN_NOTES.md
#: ("OpenBLAS blocks").
_ONE_THREAD_MNK = 1 << 18
#: Work arrays up to this size are kept between calls (see _workspace).
_KEEP_BYTES = 16 << 20
#: Samples per block of the lifted form in _simulate_diagonal: fewer sequential steps against a
#: larger product; the fastest block measured (bench/DESIGN_NOTES.md, "Lifted-form block").
_BLOCK = 4


@dataclass
class DiscreteLTI:
    """x[k+1] = A x[k] + B u[k];  y[k] = C x[k] + D u[k], from a zero initial state.

    Args:
        A: shape (n, n), the state matrix.
        B: shape (n, m), the input matrix.
        C: shape (p, n), the output matrix.
        D: shape (p, m), the feedthrough matrix.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        # Balance first (a diagonal similarity; states range from mm to kN): it lowers the
        # eigenvector condition number by orders of magnitude, and so the round-off.
        """Diagonalise the balanced A (or take its Schur form when nearly defective)."""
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
        """The largest eigenvalue magnitude of A (stable below 1); 0 for an empty A."""
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0

    def simulate(
        self, u: np.ndarray, outputs: Sequence[int] | None = None, chunk: int = 64
    ) -> np.ndarray:
        """Outputs for a batch of input sequences.

        Args:
            u: shape (..., n_samples, n_inputs); leading axes are a batch (road realisations).
            outputs: the output rows to compute (all by default).
            chunk: batch members processed at a time, to bound memory.

        Returns:
            Shape (..., n_samples, n_outputs).
        """
        u = np.asarray(u, dtype=float)
        batch_shape = u.shape[:-2]
        n_samples, n_in = u.shape[-2:]
        flat = u.reshape(-1, n_samples, n_in)
        rows = (
            np.arange(self.C.shape[0])
            if outputs is None
            else np.atleast_1d(np.asarray(outputs, dtype=int))
        )
        if self._pairs is not None:
            return self._simulate_diagonal(flat, None if outputs is None else rows, chunk).reshape(
                *batch_shape, n_samples, rows.size
            )
        CV = self.C[rows] @ self._basis
        D = self.D[rows]
        lam = self.eigenvalues
        result = np.empty((flat.shape[0], n_samples, rows.size))
        b = np.array([0.0, 1.0])
        from scipy.signal import lfilter  # see _first_order: not imported with the module

        for start in range(0, flat.shape[0], chunk):
            block = flat[start : start + chunk]  # (nb, N, m)
            drive = np.einsum("im,bkm->bik", self._modal_B, block)  # (nb, n, N) modal inputs
            modes = np.empty_like(drive)
            for i in reversed(range(lam.size)):
                if self._triangular is not None and i + 1 < lam.size:
                    # coupling to the later (already solved) modes of the triangular form
                    drive[:, i, :] += np.einsum(
                        "j,bjk->bk", self._triangular[i, i + 1 :], modes[:, i + 1 :, :]
                    )
                modes[:, i, :] = lfilter(b, np.array([1.0, -lam[i]]), drive[:, i, :], axis=-1)
            y = np.einsum("oi,bik->bko", CV, modes).real
            y += np.einsum("om,bkm->bko", D, block)
            result[start : start + chunk] = y
        return result.reshape(*batch_shape, n_samples, rows.size)

    def _plan(self, rows: np.ndarray | None) -> "_DiagonalPlan":
        """The diagonal case's matrices for output ``rows`` (None: all), built once and kept."""
        key = (_BLOCK, None if rows is None else tuple(int(r) for r in np.atleast_1d(rows)))
        plan = self._plans.get(key)
        if plan is None:
            C = self.C if rows is None else self.C[np.atleast_1d(np.asarray(rows, dtype=int))]
            D = self.D if rows is None else self.D[np.atleast_1d(np.asarray(rows, dtype=int))]
            plan = _DiagonalPlan(
                self.eigenvalues,
                self._pairs,
                self._modal_B,
                C @ self._basis,
                self.A,
                self.B,
                C,
                D,
                _BLOCK,
            )
            if len(self._plans) < 16:
                self._plans[key] = plan
        return plan

    def _simulate_diagonal(
        self, flat: np.ndarray, rows: np.ndarray | None, chunk: int
    ) -> np.ndarray:
        """The diagonal case: modal recursions at block boundaries, the rest one BLAS product.

        Lifted (block) form with L = ``_BLOCK`` samples per block: the state at the start of block
        b, in modal coordinates, follows z[b+1] = lambda^L z[b] + (the block's L inputs, weighted),
        one first-order recursion per mode over N / L blocks (the only sequential part, run by
        scipy's compiled sosfilt loop). Every output of the block is then linear in that state
        and the block's inputs,
        y[bL + j] = C A^j x[b] + sum_{i<j} C A^(j-1-i) B u[bL + i] + D u[bL + j],
        all blocks at once as one product of [modal state; inputs] (one row per block) by one
        weight matrix, in blocks of rows small enough to stay on the calling thread
        (``_ONE_THREAD_MNK``). A is real, so complex modes come in conjugate pairs: one of each
        is filtered and its real and imaginary parts are features (2 Re(c z)). Only positive
        powers lambda^j, j <= L, appear: no error grows with the block.
        """
        plan = self._plan(rows)
        nr, npair, L = plan.n_real, plan.n_pair, plan.block
        n_batch, n_samples, m = flat.shape
        W = plan.W
        n_out = W.shape[1] // L
        nblk = -(-n_samples // L)
        if nblk * L != n_samples:  # zero inputs after the end: the outputs before it are causal
            padded = np.zeros((n_batch, nblk * L, m))
            padded[:, :n_samples] = flat
            flat = padded
        result = np.empty((n_batch, nblk * L, n_out))
        step = max(1, _ONE_THREAD_MNK // (W.shape[0] * W.shape[1]))
        nm = nr + 2 * npair
        for start in range(0, n_batch, chunk):
            # (nb, blocks, L m): a view
            block = flat[start : start + chunk].reshape(-1, nblk, L * m)
            nb = block.shape[0]
            with _workspace(nm + L * m, nm, npair, nb, nblk) as (F, drive, P):
                F[nm:] = block.transpose(2, 0, 1)
                _product(
                    plan.B_in, F[nm:].reshape(L * m, nb * nblk), out=drive.reshape(nm, nb * nblk)
                )
                for j in range(nr):
                    F[j] = drive[j]
                    _first_order(plan.sos_real[j], F[j])
                if npair:
                    P.real = drive[nr : nr + npair]
                    P.imag = drive[nr + npair :]
                    for j in range(npair):
                        _first_order(plan.sos_pair[j], P[j])
                    F[nr : nr + npair] = P.real
                    F[nr + npair : nm] = P.imag
                features_T = F.reshape(F.shape[0], nb * nblk).T
                out = result[start : start + nb].reshape(nb * nblk, L * n_out)
                for r0 in range(0, nb * nblk, step):
                    np.matmul(features_T[r0 : r0 + step], W, out=out[r0 : r0 + step])
        return result[:, :n_samples] if nblk * L != n_samples else result


class _DiagonalPlan:
    """What _simulate_diagonal needs for one system and output selection, computed once.

    Features of block b: [z_r[b]; Re z_p[b]; Im z_p[b]; u[bL], ..., u[bL + L - 1]] (z_r the real
    modes, z_p one of each conjugate pair, at the block's start); outputs of the block, row-wise
    [y[bL]; ...; y[bL + L - 1]], = features^T W.
    """

    def __init__(
        self,
        lam: np.ndarray,
        pairs: tuple,
        modal_B: np.ndarray,
        CV: np.ndarray,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        D: np.ndarray,
        block: int,
    ):
        real_idx, pair_idx = pairs
        L = self.block = int(block)
        nr, npair = self.n_real, self.n_pair = real_idx.size, pair_idx.size
        n_out, m = D.shape
        lam_r, lam_p = lam[real_idx].real, lam[pair_idx]
        # boundary drive: z[b+1] = lam^L z[b] + sum_i lam^(L-1-i) beta u[bL+i]; rows: real modes,
        # Re and Im of the paired modes; columns: the block's inputs (sample i, input c)
        back = np.arange(L - 1, -1, -1)
        g_r = (lam_r[:, None] ** back[None, :])[:, :, None] * modal_B[real_idx].real[:, None, :]
        g_p = (lam_p[:, None] ** back[None, :])[:, :, None] * modal_B[pair_idx][:, None, :]
        self.B_in = np.ascontiguousarray(
            np.vstack(
                [
                    g_r.reshape(nr, L * m),
                    g_p.real.reshape(npair, L * m),
                    g_p.imag.reshape(npair, L * m),
                ]
            )
        )
        # weights: modal state -> y[bL + j] through C A^j (= CV lam^j), inputs -> through the
        # Markov parameters (D at i = j, C A^(j-1-i) B before, nothing after)
        W = np.zeros((nr + 2 * npair + L * m, L, n_out))
        ahead = np.arange(L)
        W[:nr] = CV[:, real_idx].real.T[:, None, :] * (lam_r[:, None] ** ahead[None, :])[:, :, None]
        cp = CV[:, pair_idx].T[:, None, :] * (lam_p[:, None] ** ahead[None, :])[:, :, None]
        W[nr : nr + npair] = 2.0 * cp.real
        W[nr + npair : nr + 2 * npair] = -2.0 * cp.imag
        markov = [D]
        CA = C
        for _ in range(L - 1):
            markov.append(CA @ B)
            CA = CA @ A
        T = W[nr + 2 * npair :].reshape(L, m, L, n_out)
        for i in range(L):
            for j in range(i, L):
                T[i, :, j, :] = markov[j - i].T
        self.W = np.ascontiguousarray(W.reshape(W.shape[0], L * n_out))
        # z[k+1] = a z[k] + drive[k] is the section b = [0, 1, 0], a = [1, -a, 0], here a = lam^L
        self.sos_real = [np.array([[0.0, 1.0, 0.0, 1.0, -(lam_r[j] ** L), 0.0]]) for j in range(nr)]
        self.sos_pair = [
            np.array([[0.0, 1.0, 0.0, 1.0, -(lam_p[j] ** L), 0.0]], dtype=complex)
            for j in range(npair)
        ]


_kept_workspace: tuple | None = None
_workspace_lock = threading.Lock()


@contextmanager
def _workspace(n_features: int, n_drive: int, n_pair: int, n_batch: int, n_steps: int):
    """(features F, modal drive, paired modes P) for one chunk, reused from the previous call.

    A fresh array of a few MB costs a page fault per 4 kB page whenever the allocator has given
    the memory back to the system in between, which another large computation (scipy's lsim,
    say) makes it do (measured: bench/DESIGN_NOTES.md, "ride_sim.core.lti: the lifted form and
    its work arrays"). One set is kept, for single-realisation sizes (at most _KEEP_BYTES); a
    concurrent caller gets its own.
    """
    global _kept_workspace
    shapes = (
        (n_features, n_batch, n_steps),
        (n_drive, n_batch, n_steps),
        (n_pair, n_batch, n_steps),
    )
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
    import scipy.signal

    x[...] = scipy.signal.sosfilt(sos, x, axis=-1)


def _scipy_first_order():
    """Scipy's compiled loop behind sosfilt, run in place without sosfilt's per-call checks.

    Falls back to the public sosfilt when that private loop is missing or behaves differently.
    """
    try:
        from scipy.signal._sosfilt import _sosfilt as sosfilt_inplace

        def first_order(sos: np.ndarray, x: np.ndarray) -> None:
            """Apply the first-order section ``sos`` along the last axis of x (2-D), in place."""
            sosfilt_inplace(sos, x, np.zeros((x.shape[0], 1, 2), dtype=x.dtype))

        for dtype, lam in ((float, 0.5), (complex, 0.5 + 0.5j)):  # what the fast path calls it with
            probe = np.array([[1.0, 2.0, 3.0]], dtype=dtype)
            first_order(np.array([[0.0, 1.0, 0.0, 1.0, -lam, 0.0]], dtype=dtype), probe)
            if not np.allclose(probe, [[0.0, 1.0, 2.0 + lam]], rtol=0, atol=1e-15):
                raise ImportError("scipy's _sosfilt behaves differently")
        return first_order
    except Exception:  # noqa: BLE001 - another scipy, whatever changed: the public function
        return _first_order_public


def _first_order(sos: np.ndarray, x: np.ndarray) -> None:
    """The first-order section ``sos`` along the last axis of x, in place.

    scipy.signal is imported on the first call, not with this module: each node process builds
    controllers but never runs the fast path, and should not pay for that import (its cost:
    bench/DESIGN_NOTES.md, "ride_sim.core.lti: the lifted form and its work arrays").
    """
    global _first_order
    _first_order = _scipy_first_order()
    _first_order(sos, x)


def _product(A: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A @ X for a small A and a wide X, in column blocks OpenBLAS runs on the calling thread."""
    if out is None:
        out = np.empty((A.shape[0], X.shape[1]), dtype=np.result_type(A, X))
    step = max(1, _ONE_THREAD_MNK // max(1, A.shape[0] * A.shape[1]))
    for c0 in range(0, X.shape[1], step):
        np.matmul(A, X[:, c0 : c0 + step], out=out[:, c0 : c0 + step])
    return out


def _conjugate_pairs(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Split eigenvalues into real ones and conjugate pairs, in LAPACK's real-matrix order.

    Returns:
        (indices of the real eigenvalues, index of the first of each conjugate pair), or None when
        the eigenvalues are not in that order (real, or pairs a + bi, a - bi adjacent).
    """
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


def plant_discrete(
    model: Model, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linear plant's exact zero-order-hold matrices at ``rate_hz``.

    Returns:
        (Ad, Bd, C, D): Ad (n, n), Bd (n, m), C (p, n), D (p, m), in the model's input and output
        order.
    """
    A, B, C, D = model.state_space()
    Ad, Bd = discretise(A, B, 1.0 / rate_hz)
    return Ad, Bd, C, D


def closed_loop(
    model: Model,
    rate_hz: float,
    *,
    controller_ss: tuple | None = None,
    sensor_cols: Sequence[int] = (),
    actuator_cols: Sequence[int] = (),
    delay_steps: int = 1,
) -> DiscreteLTI:
    """The closed loop from road inputs [z per contact, dz/dt per contact] to all plant outputs.

    Args:
        model: the plant model.
        rate_hz: the loop rate in Hz.
        controller_ss: (Ac, Bc, Cc, Dc), discrete at the same rate, from the sensor values to the
            forces; None: passive.
        sensor_cols: the plant outputs the controller reads.
        actuator_cols: the plant inputs the controller's forces drive.
        delay_steps: samples between a measurement and the command computed from it acting.

    Returns:
        The closed loop as a DiscreteLTI.
    """
    return DiscreteLTI(
        *assemble_closed_loop(
            plant_discrete(model, rate_hz),
            model,
            controller_ss=controller_ss,
            sensor_cols=sensor_cols,
            actuator_cols=actuator_cols,
            delay_steps=delay_steps,
        )
    )


def assemble_closed_loop(
    plant: tuple,
    model: Model,
    *,
    controller_ss: tuple | None = None,
    sensor_cols: Sequence[int] = (),
    actuator_cols: Sequence[int] = (),
    delay_steps: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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
    if delay_steps < 0:
        raise ValueError("delay_steps must be >= 0")
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in controller_ss)
    na = len(actuator_cols)
    nxc = Ac.shape[0] if Ac.size else 0
    Bf, Df = Bd[:, list(actuator_cols)], Dp[:, list(actuator_cols)]
    S = np.zeros((len(sensor_cols), Cp.shape[0]))
    S[np.arange(len(sensor_cols)), list(sensor_cols)] = 1.0
    if delay_steps == 0:
        return _assemble_zero_delay(Ad, Br, Bf, Cp, Dr, Df, S, Ac, Bc, Cc, Dc, nxc)
    n = nx + nxc + na * delay_steps
    A = np.zeros((n, n))
    B = np.zeros((n, nc2))
    w1 = slice(nx + nxc, nx + nxc + na)
    Sx, Sr, Sw = S @ Cp, S @ Dr, S @ Df
    A[:nx, :nx] = Ad
    A[:nx, w1] = Bf
    B[:nx] = Br
    if nxc:
        A[nx : nx + nxc, :nx] = Bc @ Sx
        A[nx : nx + nxc, nx : nx + nxc] = Ac
        A[nx : nx + nxc, w1] = Bc @ Sw
        B[nx : nx + nxc] = Bc @ Sr
    for j in range(delay_steps - 1):  # shift register: w_j <- w_{j+1}
        dst = slice(nx + nxc + na * j, nx + nxc + na * (j + 1))
        src = slice(nx + nxc + na * (j + 1), nx + nxc + na * (j + 2))
        A[dst, src] = np.eye(na)
    newest = slice(nx + nxc + na * (delay_steps - 1), n)
    if nxc:
        A[newest, nx : nx + nxc] = Cc
    A[newest, :nx] += Dc @ Sx
    A[newest, w1] += Dc @ Sw
    B[newest] = Dc @ Sr
    C = np.zeros((Cp.shape[0], n))
    C[:, :nx] = Cp
    C[:, w1] = Df
    return A, B, C, Dr.copy()


def _assemble_zero_delay(Ad, Br, Bf, Cp, Dr, Df, S, Ac, Bc, Cc, Dc, nxc):
    """The loop in which the command answering measurement k acts in step k (no delay).

    f_k = Cc xc_k + Dc s_k with s_k = Sx x_k + Sr r_k + Sw f_k. Without an algebraic loop
    (Dc Sw = 0, checked here) f_k = Cc xc_k + Dc (Sx x_k + Sr r_k), and the state is [x, xc]:
        x_{k+1}  = (Ad + Bf Dc Sx) x + Bf Cc xc + (Br + Bf Dc Sr) r
        xc_{k+1} = Ac xc + Bc (Sx x + Sr r + Sw f_k)
        y_k      = Cp x + Dr r + Df f_k
    """
    Sx, Sr, Sw = S @ Cp, S @ Dr, S @ Df
    if np.any(Dc @ Sw != 0.0):
        raise ValueError(
            "delay_steps 0: the controller's feedthrough times the plant's (Dc Sw) is not zero: "
            "an algebraic loop"
        )
    nx = Ad.shape[0]
    n = nx + nxc
    # f_k = Fx x + Fc xc + Fr r
    Fx, Fr = Dc @ Sx, Dc @ Sr
    Fc = Cc if nxc else np.zeros((Dc.shape[0], 0))
    A = np.zeros((n, n))
    B = np.zeros((n, Br.shape[1]))
    A[:nx, :nx] = Ad + Bf @ Fx
    A[:nx, nx:] = Bf @ Fc
    B[:nx] = Br + Bf @ Fr
    if nxc:
        A[nx:, :nx] = Bc @ (Sx + Sw @ Fx)
        A[nx:, nx:] = Ac + Bc @ Sw @ Fc
        B[nx:] = Bc @ (Sr + Sw @ Fr)
    C = np.zeros((Cp.shape[0], n))
    C[:, :nx] = Cp + Df @ Fx
    C[:, nx:] = Df @ Fc
    return A, B, C, Dr + Df @ Fr
