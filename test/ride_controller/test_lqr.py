"""LQR on the 2-DOF quarter car against independent computations (Riccati iteration, python-control)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ride_controller import build_controller
from ride_controller.closed_loop import build_closed_loop
from ride_sim.core.engine import simulate
from ride_sim.core.model import load_model

RATE = 200.0   # a low rate makes the delay and the cross term matter
WEIGHTS = {"body.z.acc": 1.0, "suspension.deflection": 2.0e3, "tyre.deflection": 1.0e4}
R_FORCE = 1.0e-7


@pytest.fixture(scope="module")
def model():
    return load_model("quarter_car_2dof")


def zoh(A, B, dt):
    """ZOH by the matrix exponential of [[A, B], [0, 0]] (written here, not the library's)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def riccati_by_iteration(A, B, Q, R, N=None, tol=1e-13, max_iter=200000):
    """Iterate the discrete Riccati difference equation to its fixed point."""
    N = np.zeros((A.shape[0], B.shape[1])) if N is None else N
    P = Q.copy()
    for _ in range(max_iter):
        G = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + N.T)
        P_next = A.T @ P @ A - (A.T @ P @ B + N) @ G + Q
        if np.max(np.abs(P_next - P)) <= tol * np.max(np.abs(P_next)):
            return P_next, np.linalg.solve(R + B.T @ P_next @ B, B.T @ P_next @ A + N.T)
        P = P_next
    raise AssertionError("Riccati iteration did not converge")


def performance_matrices(model):
    A, B, C, D = model.state_space()
    f = model.input_names.index("actuator.suspension.force")
    rows = [model.output_names.index(n) for n in WEIGHTS]
    return A, B[:, [f]], C[rows], D[rows][:, [f]], np.diag(list(WEIGHTS.values()))


def test_delay_aware_lqr_matches_riccati_iteration_and_closed_loop_poles(model):
    ctl = build_controller({"type": "lqr", "weights": WEIGHTS, "force_weight": R_FORCE}, model, RATE)
    A, Bf, Cz, Dz, Qz = performance_matrices(model)
    Ad, Bd = zoh(A, Bf, 1.0 / RATE)
    n = Ad.shape[0]
    # augmented with the force in flight p (acts now); the decision c becomes p next step
    Aa = np.block([[Ad, Bd], [np.zeros((1, n)), np.zeros((1, 1))]])
    Ba = np.vstack([np.zeros((n, 1)), np.ones((1, 1))])
    H = np.hstack([Cz, Dz])                        # z = Cz x + Dz p: acceleration sees the force
    Qa = H.T @ Qz @ H
    _, K = riccati_by_iteration(Aa, Ba, Qa, np.array([[R_FORCE]]))
    np.testing.assert_allclose(ctl.design.K, K, rtol=1e-7)
    expected = np.linalg.eigvals(Aa - Ba @ K)
    # the generic closed loop (plant ZOH + one-sample delay + the controller's LTI form) has
    # these poles plus one at 0 (the controller's copy of the force in flight)
    got = build_closed_loop(model, ctl, rate_hz=RATE).eigenvalues()
    got = got[np.argsort(np.abs(got))][1:]
    assert np.abs(np.sort_complex(got) - np.sort_complex(expected)).max() < 1e-8
    assert np.abs(expected).max() < 1.0


def test_no_delay_design_with_cross_term_matches_python_control(model):
    import control  # python-control: requirements-dev.txt (make test installs it)
    ctl = build_controller({"type": "lqr", "weights": WEIGHTS, "force_weight": R_FORCE, "design_delay_steps": 0},
                           model, RATE)
    A, Bf, Cz, Dz, Qz = performance_matrices(model)
    Ad, Bd = zoh(A, Bf, 1.0 / RATE)
    Q = Cz.T @ Qz @ Cz
    N = Cz.T @ Qz @ Dz                              # the cross weight from acceleration
    R = np.array([[R_FORCE]]) + Dz.T @ Qz @ Dz
    K_ctrl, _, _ = control.dlqr(Ad, Bd, Q, R, N)
    np.testing.assert_allclose(ctl.design.K, K_ctrl, rtol=1e-7)
    _, K_iter = riccati_by_iteration(Ad, Bd, Q, R, N)
    np.testing.assert_allclose(ctl.design.K, K_iter, rtol=1e-7)
    # dropping N gives a different (wrong) gain: the cross term matters here
    K_no_n, _, _ = control.dlqr(Ad, Bd, Q, R)
    assert np.abs(K_no_n - K_ctrl).max() > 1e-3 * np.abs(K_ctrl).max()


def test_lqr_runs_through_the_sensor_interface_and_matches_the_lti_loop(model):
    ctl = build_controller({"type": "lqr", "weights": WEIGHTS, "force_weight": R_FORCE}, model, RATE)
    assert list(ctl.sensor_names) == model.state_names == ["wheel.z.pos", "body.z.pos", "wheel.z.vel", "body.z.vel"]

    class Bump:
        def sample(self, t, contacts, hold_s=None):  # (the Road protocol; no jumps)
            z = np.where((t > 0.2) & (t < 0.4), 0.02 * np.sin(np.pi * (t - 0.2) / 0.2) ** 2, 0.0)
            vz = np.where((t > 0.2) & (t < 0.4), 0.02 * np.pi / 0.2 * np.sin(2 * np.pi * (t - 0.2) / 0.2), 0.0)
            return z[np.newaxis], vz[np.newaxis]

    res = simulate(model, Bump(), ctl, duration_s=2.0, rate_hz=RATE)
    assert res.meta["limited_samples"] == 0
    z, vz = Bump().sample(res.t_s, model.contacts)
    y = build_closed_loop(model, ctl, rate_hz=RATE).simulate(np.vstack([z, vz]))
    scale = np.abs(res.outputs).max(axis=0) + 1e-30
    assert np.max(np.abs(y.T - res.outputs) / scale) < 1e-9
    # it does what it is weighted for: less body acceleration than passive on the same bump
    passive = simulate(model, Bump(), None, duration_s=2.0, rate_hz=RATE)
    rms = lambda r: np.sqrt(np.mean(r.output("body.z.acc") ** 2))  # noqa: E731
    assert rms(res) < rms(passive)
