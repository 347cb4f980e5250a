"""Tests of the LQG tracker of Lemma 4.2 (securetrack_cli.control, eqs. 9-11, 14-15)."""
import numpy as np
import pytest

from securetrack_cli.simulation import tracker as control
from securetrack_cli.model import quadrotor as model


@pytest.fixture(scope="module")
def plant():
    a, b = model.linear_model()
    return a, b, np.eye(12), np.eye(4)


def test_riccati_solves_eq9_and_matches_backward_recursion(plant):
    a, b, q, r = plant
    s, ell, z = control.lqr_steady_state(a, b, q, r)
    # eq. (9) at steady state: S = A' S Z A + Q, with Z, L of eq. (10)
    assert np.allclose(ell, b.T @ s @ b + r)
    assert np.allclose(z, np.eye(12) - b @ np.linalg.solve(ell, b.T @ s))
    resid = a.T @ s @ z @ a + q - s
    assert np.max(np.abs(resid)) <= 1e-9 * np.max(np.abs(s))
    assert np.allclose(s, s.T) and np.min(np.linalg.eigvalsh(s)) > 0
    # the backward recursion (9)-(10) from S_{N+1} = Q converges to the same S
    sk = q.copy()
    for _ in range(3000):
        lk = b.T @ sk @ b + r
        zk = np.eye(12) - b @ np.linalg.solve(lk, b.T @ sk)
        sk = a.T @ sk @ zk @ a + q
    assert np.max(np.abs(sk - s)) <= 1e-8 * np.max(np.abs(s))
    # the closed loop A Z is stable (Lemma 4.2 proof)
    assert np.max(np.abs(np.linalg.eigvals(a @ z))) < 1


def test_feedforward_matches_plain_loop():
    rng = np.random.default_rng(1)
    n, N = 5, 30
    a = rng.standard_normal((n, n)) * 0.4
    s = rng.standard_normal((n, n))
    s = s @ s.T + np.eye(n)
    z = rng.standard_normal((n, n)) * 0.3
    d = rng.standard_normal((N + 2, n))
    q = control.feedforward(a, s, z, d)
    ref = np.zeros((N + 2, n))           # q_{N+1} = 0
    for k in range(N, -1, -1):           # q_k = A' Z' (q_{k+1} + S (A d_k - d_{k+1}))
        ref[k] = a.T @ z.T @ (ref[k + 1] + s @ (a @ d[k] - d[k + 1]))
    assert q.shape == (N + 2, n)
    assert np.allclose(q, ref, rtol=1e-12, atol=1e-12)


def test_tracker_is_the_finite_horizon_optimum(plant):
    """Eq. (15) with q of eq. (11) is the exact minimiser of the noise-free cost (8) with
    terminal weight Q_{N+1} = S (then S_k = S for all k): compare with the solution of the
    same problem as one least-squares problem in u_0..u_N."""
    a, b, q, r = plant
    s, ell, z = control.lqr_steady_state(a, b, q, r)
    rng = np.random.default_rng(2)
    N, n, l = 25, 12, 4
    d = rng.standard_normal((N + 2, n))
    x0 = rng.standard_normal(n)
    qff = control.feedforward(a, s, z, d)
    # closed loop with the tracker
    x, us = x0.copy(), []
    for k in range(N + 1):
        u = control.tracking_input(x, d[k + 1], qff[k + 1], b, s, ell, a)
        us.append(u)
        x = a @ x + b @ u
    us = np.concatenate(us)
    # least squares: x_k = A^k x0 + sum_j A^{k-1-j} B u_j
    phi = [np.linalg.matrix_power(a, k) for k in range(N + 2)]
    rows, rhs = [], []
    lq, ls, lr = np.linalg.cholesky(q).T, np.linalg.cholesky(s).T, np.linalg.cholesky(r).T
    for k in range(N + 2):
        g = np.zeros((n, l * (N + 1)))
        for j in range(k):
            g[:, j * l:(j + 1) * l] = phi[k - 1 - j] @ b
        w = lq if k <= N else ls
        rows.append(w @ g)
        rhs.append(w @ (d[k] - phi[k] @ x0))
    for j in range(N + 1):
        g = np.zeros((l, l * (N + 1)))
        g[:, j * l:(j + 1) * l] = lr
        rows.append(g)
        rhs.append(np.zeros(l))
    u_ls = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    assert np.allclose(us, u_ls, rtol=1e-7, atol=1e-7 * np.max(np.abs(u_ls)))


def test_tracking_input_vectorised(plant):
    a, b, q, r = plant
    s, ell, z = control.lqr_steady_state(a, b, q, r)
    rng = np.random.default_rng(3)
    xh = rng.standard_normal((7, 12))
    dn, qn = rng.standard_normal(12), rng.standard_normal(12)
    u = control.tracking_input(xh, dn, qn, b, s, ell, a)
    assert u.shape == (7, 4)
    for i in range(7):
        ui = -np.linalg.inv(ell) @ b.T @ (s @ (a @ xh[i] - dn) + qn)
        assert np.allclose(u[i], ui)
        assert np.allclose(control.tracking_input(xh[i], dn, qn, b, s, ell, a), ui)
    kk, g = control.tracking_gains(a, b, s, ell)
    assert np.allclose(u, (g @ (s @ dn - qn))[None] - xh @ kk.T)


def test_noise_free_plant_follows_the_circle(plant):
    """Exact state, no noise: after the transient the UAV is within 5 cm of the circle
    (measured: 1.6 cm; the tracker trades the residual against the zero-tilt reference)."""
    a, b, q, r = plant
    s, ell, z = control.lqr_steady_state(a, b, q, r)
    steps, extra = 600, 500
    d = control.circle_reference((0, 0, 30), 30, 60, 0.1, steps + extra)
    qff = control.feedforward(a, s, z, d)
    x = np.zeros(12)
    err = []
    for k in range(steps):
        x = a @ x + b @ control.tracking_input(x, d[k + 1], qff[k + 1], b, s, ell, a)
        err.append(np.linalg.norm(x[:3] - d[k + 1, :3]))
    err = np.array(err)
    assert err[0] > 30                  # it starts far from the circle (at the origin)
    assert np.max(err[200:]) < 0.05     # and follows it after 20 s


def test_circle_reference_geometry():
    d = control.circle_reference((0, 0, 30), 30, 60, 0.1, 600)
    assert d.shape == (602, 12)
    rad = np.hypot(d[:, 0], d[:, 1])
    assert np.allclose(rad, 30) and np.allclose(d[:, 2], 30)
    assert np.allclose(d[0, :3], (30, 0, 30))      # phase 0 when the centre is above the origin
    assert np.allclose(d[600, :3], d[0, :3])       # one period = 600 samples
    speed = np.hypot(d[:, 6], d[:, 7])
    assert np.allclose(speed, 2 * np.pi * 30 / 60)
    fd = (d[2:, :2] - d[:-2, :2]) / 0.2            # velocity states = derivative of position
    assert np.allclose(fd, d[1:-1, 6:8], rtol=1e-3)
    assert np.all(d[:, [3, 4, 5, 8, 9, 10, 11]] == 0)
    # off-centre circle: starts at the point closest to the origin
    d2 = control.circle_reference((50, 0, 10), 20, 30, 0.1, 10)
    assert np.allclose(d2[0, :3], (30, 0, 10))
    with pytest.raises(ValueError):
        control.circle_reference((0, 0), 1, 1, 0.1, 3)
