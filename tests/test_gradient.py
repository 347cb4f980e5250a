"""The exact sensitivities of the bound (bound/gradient.py) against central (or one-sided
second-order) differences of the compiled kernels and against closed forms."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import securetrack_cli as st
from securetrack_cli.bound.gradient import gradient_points, gradient_policy
from securetrack_cli.bound.solve import j_est_matrices
from securetrack_cli.model.chain import policy_matrix

H = 1e-6
RTOL = 1e-6


def _j(system, p, q, alpha, wait):
    return float(j_est_matrices(system, policy_matrix(p, q), alpha=alpha, wait=wait,
                                tol=1e-12))


def _difference(f, x):
    """Central difference, or the one-sided second-order one on the box edges."""
    if x - H < 0:
        return (-3 * f(x) + 4 * f(x + H) - f(x + 2 * H)) / (2 * H)
    if x + H > 1:
        return (3 * f(x) - 4 * f(x - H) + f(x - 2 * H)) / (2 * H)
    return (f(x + H) - f(x - H)) / (2 * H)


def _check_against_differences(system, p, q, alpha, wait):
    g = gradient_points(system, p, q, alpha=alpha, wait=wait)
    j = _j(system, p, q, alpha, wait)
    assert g.J == pytest.approx(j, rel=1e-11)
    numeric = (_difference(lambda x: _j(system, x, q, alpha, wait), p),
               _difference(lambda x: _j(system, p, x, alpha, wait), q),
               _difference(lambda x: _j(system, p, q, x, wait), alpha))
    for exact, fd in zip((g.dp, g.dq, g.dalpha), numeric):
        assert exact == pytest.approx(fd, rel=RTOL, abs=1e-8 * j)
    return g


@pytest.fixture(scope="module")
def paper():
    return st.load_scenario(None).system()


@pytest.fixture(scope="module")
def bursty():
    return st.load_scenario({"name": "bursty", "attack": {"model": "bursty",
                                                          "correlation": 0.5}}).system()


# one point inside each regime of Fig. 2 (by the optimum at that alpha), an interior
# (p, q) and the optimum's own edge
PAPER_POINTS = [
    (0.3, 0.6, 0.30, 0), (0.0, 1.0, 0.30, 0),       # all-GPS: p* = 0 (one-sided dp)
    (0.004, 0.9, 0.38, 0), (0.5, 0.5, 0.55, 1),     # mixed
    (1.0, 1.0, 0.42, 0), (0.2, 0.9, 0.62, 2),       # periodic: p = q = 1 (one-sided)
    (1.0, 0.0, 0.50, 1), (0.7, 0.2, 0.66, 2),       # all-camera: q = 0 (one-sided dq)
    (0.4, 0.3, 0.0, 0),                             # alpha = 0 (one-sided dalpha)
]


@pytest.mark.parametrize("p, q, alpha, wait", PAPER_POINTS)
def test_paper_derivatives_equal_differences(paper, p, q, alpha, wait):
    _check_against_differences(paper, p, q, alpha, wait)


@pytest.mark.parametrize("p, q, alpha, wait", [
    (0.3, 0.6, 0.2, 0), (0.0, 1.0, 0.1, 0), (0.5, 0.5, 0.3, 1), (1.0, 1.0, 0.3, 1),
    (1.0, 0.0, 0.5, 1), (0.5, 0.5, 0.0, 0)])
def test_bursty_derivatives_equal_differences(bursty, p, q, alpha, wait):
    assert bursty.paper_matrices() is None  # the general kernel
    _check_against_differences(bursty, p, q, alpha, wait)


def test_three_sensors_matrix_gradient_equals_differences():
    system = st.load_scenario("configs/three-sensors.yaml").system()
    P = np.array([[0.5, 0.3, 0.2], [0.2, 0.6, 0.2], [0.1, 0.4, 0.5]])
    rng = np.random.default_rng(3)
    for alpha, wait in ((0.3, 0), (0.6, 2)):
        g = gradient_policy(system, P, alpha=alpha, wait=wait)
        np.testing.assert_allclose(g.dP.sum(axis=1), 0.0, atol=1e-12)
        J = lambda pol, a=alpha: float(j_est_matrices(system, pol, alpha=a, wait=wait,
                                                      tol=1e-12))
        assert g.J == pytest.approx(J(P), rel=1e-11)
        for _ in range(3):  # random directions with rows summing to 0
            e = rng.normal(size=(3, 3))
            e -= e.mean(axis=1, keepdims=True)
            fd = (J(P + H * e) - J(P - H * e)) / (2 * H)
            assert np.sum(g.dP * e) == pytest.approx(fd, rel=RTOL, abs=1e-8 * g.J)
        fd = (J(P, alpha + H) - J(P, alpha - H)) / (2 * H)
        assert g.dalpha == pytest.approx(fd, rel=RTOL)
    # on an edge of the simplex (row 0 never picks the UWB): one-sided, into the simplex
    edge = np.array([[0.7, 0.3, 0.0], [0.2, 0.6, 0.2], [0.1, 0.4, 0.5]])
    g = gradient_policy(system, edge, alpha=0.3, wait=0)
    e = np.zeros((3, 3))
    e[0, 2], e[0, 0] = 1.0, -1.0
    J0 = lambda t: float(j_est_matrices(system, edge + t * e, alpha=0.3, wait=0, tol=1e-12))
    fd = (-3 * J0(0) + 4 * J0(H) - J0(2 * H)) / (2 * H)
    assert np.sum(g.dP * e) == pytest.approx(fd, rel=RTOL)


def _paper_matrices(system):
    a, w, c, v1, v2 = system.paper_matrices()
    return a, w, c, v1, v2


def test_all_gps_at_alpha_0_is_the_dare(paper):
    a, w, c, v1, _ = _paper_matrices(paper)
    x = solve_discrete_are(a.T, c.T, w, v1)  # the prior covariance of the GPS-only filter
    for q in (1.0, 0.4):
        g = gradient_points(paper, 0.0, q, alpha=0.0, wait=1)
        assert g.J == pytest.approx(np.trace(x), rel=1e-10)
        assert g.dq == 0.0  # the camera's modes stay transient: J(0, q) is flat in q


@pytest.mark.parametrize("wait", [0, 2])
def test_all_camera_is_the_lifted_periodic_filter(paper, wait):
    a, w, c, _, v2 = _paper_matrices(paper)
    n = a.shape[0]
    powers = [np.linalg.matrix_power(a, l) for l in range(wait + 2)]
    w_lift = sum(powers[l] @ w @ powers[l].T for l in range(wait + 1))
    x = solve_discrete_are(powers[wait + 1].T, c.T, w_lift, v2)  # prior at the measurement
    post = x - x @ c.T @ np.linalg.solve(c @ x @ c.T + v2, c @ x)
    priors = []
    for l in range(1, wait + 2):  # the priors of the D + 1 steps after a measurement
        priors.append(powers[l] @ post @ powers[l].T
                      + sum((powers[t] @ w @ powers[t].T for t in range(l)), np.zeros((n, n))))
    np.testing.assert_allclose(priors[-1], x, rtol=1e-9, atol=1e-9)
    for alpha in (0.0, 0.7):
        g = gradient_points(paper, 1.0, 0.0, alpha=alpha, wait=wait)
        assert g.J == pytest.approx(np.mean([np.trace(pr) for pr in priors]), rel=1e-10)
        assert g.dp == 0.0 and g.dalpha == 0.0


@pytest.mark.parametrize("wait", [0, 1])
def test_periodic_at_alpha_0_is_the_periodic_riccati(paper, wait):
    a, w, c, v1, v2 = _paper_matrices(paper)

    def update(x, v):  # eq. (21): measurement update with (C, v), then the prediction
        return a @ (x - x @ c.T @ np.linalg.solve(c @ x @ c.T + v, c @ x)) @ a.T + w

    x = np.eye(a.shape[0])
    for _ in range(3000):  # the (D + 2)-periodic Riccati recursion: GPS, D waits, camera
        cycle = [update(x, v1)]
        for _ in range(wait):
            cycle.append(a @ cycle[-1] @ a.T + w)
        cycle.append(update(cycle[-1], v2))
        x = cycle[-1]
    g = gradient_points(paper, 1.0, 1.0, alpha=0.0, wait=wait)
    assert g.J == pytest.approx(np.mean([np.trace(y) for y in cycle]), rel=1e-10)


def test_divergence_and_no_stationary_distribution(paper):
    g = st.gradient(0.0, 1.0, alpha=1.0, wait=0)  # the GPS always jammed: J = +inf
    assert g.J == np.inf and all(np.isnan(v) for v in g[1:])
    assert all(np.isnan(v) for v in st.gradient(0.0, 0.0, alpha=0.3, wait=0))
    with pytest.raises(st.UserError):
        st.gradient(0.5, 0.5, alpha=0.2, wait=0, scenario="configs/three-sensors.yaml")


# one point per regime and kind of face: interior, each face of the box (p = 0, q = 0 where
# a direction makes a transient mode recurrent; p = 1, q = 1), alpha = 0 and 1
FACE_POINTS = [(p, q, a, d) for d in (0, 1, 2) for (p, q, a) in [
    (0.37, 0.81, 0.45), (0.0, 0.7, 0.3), (0.6, 0.0, 0.7), (1.0, 1.0, 0.6), (1.0, 0.4, 0.2),
    (0.3, 1.0, 0.0), (0.3, 0.6, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 1.0)]]


@pytest.mark.parametrize("p, q, alpha, wait", FACE_POINTS)
def test_compiled_adjoint_equals_the_numpy_one(paper, p, q, alpha, wait):
    """The compiled adjoint of the folded system (kernels/paper_adjoint.py, with the limit
    from inside on the faces) against the adjoint on the unfolded chain in numpy, whose
    face derivatives are exact conditional covariances: two independent derivations."""
    fast = gradient_points(paper, p, q, alpha=alpha, wait=wait)
    plain = gradient_points(paper, p, q, alpha=alpha, wait=wait, compiled=False)
    assert fast.J == pytest.approx(plain.J, rel=1e-12)
    for a, b in zip(fast[1:], plain[1:]):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-10)


def test_batched_compiled_gradient_is_the_pointwise_one(paper):
    """gradient_arrays over many points of one call (warm starts along the batch) equals
    the gradient of each point alone; its faces and corners too."""
    from securetrack_cli.bound.gradient import gradient_arrays

    rng = np.random.default_rng(5)
    p = np.concatenate([rng.uniform(0, 1, 12), [0.0, 0.0, 1.0, 1.0, 0.5]])
    q = np.concatenate([rng.uniform(0, 1, 12), [1.0, 0.3, 0.0, 1.0, 0.0]])
    j, g = gradient_arrays(paper, p, q, alpha=0.41, wait=1)
    for k in range(p.size):
        one = gradient_points(paper, p[k], q[k], alpha=0.41, wait=1)
        assert j[k] == pytest.approx(one.J, rel=1e-11)
        np.testing.assert_allclose(g[k], one[1:], rtol=1e-8, atol=1e-9)


def test_a_rounding_policy_entry_is_a_transient_mode():
    """p = 1.4e-17 (a boundary search's rounding of p = 0) on the realistic scenario (loss
    jamming, an always-on IMU, bursts): the camera's modes are transient to the kernels
    (below PI_TRANSIENT), and so to the adjoint, in every direction: the gradient is the
    one at p = 0, finite (it ended in an IndexError of the Stein system)."""
    system = st.load_scenario("configs/realistic.yaml").system()
    at_zero = gradient_points(system, 0.0, 1.0, alpha=0.8375, wait=2, compiled=False)
    rounded = gradient_points(system, 1.3877787807814457e-17, 1.0, alpha=0.8375, wait=2,
                              compiled=False)
    assert np.all(np.isfinite(at_zero))
    np.testing.assert_allclose(rounded, at_zero, rtol=1e-12, atol=0)


# the general kernel's faces: interior, p = 0, q = 0, p = q = 1, alpha = 0 and 1
GENERAL_POINTS = [(0.37, 0.81, 0.45, 0), (0.0, 0.7, 0.3, 1), (0.6, 0.0, 0.7, 2),
                  (1.0, 1.0, 0.6, 1), (0.3, 1.0, 0.0, 2), (0.3, 0.6, 1.0, 0),
                  (0.0, 1.0, 0.0, 1)]


@pytest.fixture(scope="module")
def realistic():
    return st.load_scenario("configs/realistic.yaml").system()


@pytest.mark.parametrize("which", ["bursty", "realistic"])
def test_compiled_general_adjoint_equals_the_numpy_one(which, request):
    """The compiled adjoint of the general kernel's folded system
    (kernels/general_adjoint.py, complex-step weights, the limit from inside on the faces)
    against the adjoint on the unfolded chain in numpy: two independent derivations, on
    Bernoulli-free bursty jamming and on loss jamming with an always-on IMU."""
    from securetrack_cli.bound.solve import capabilities, gradient_general_points

    system = request.getfixturevalue(which)
    assert capabilities(system) == type(capabilities(system))("general", True)
    for p, q, alpha, wait in GENERAL_POINTS:
        j, g = gradient_general_points(system, wait, alpha, [p], [q])
        plain = gradient_points(system, p, q, alpha=alpha, wait=wait, compiled=False)
        assert j[0] == pytest.approx(plain.J, rel=1e-12)
        np.testing.assert_allclose(g[0], plain[1:], rtol=1e-7, atol=1e-9 * plain.J)
