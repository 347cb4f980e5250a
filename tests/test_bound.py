"""The steady-state bound of eq. (22) and the optimum of eq. (24)."""
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings, strategies as st

from securetrack_cli.bound.decouple import decouple
from securetrack_cli.bound.maps import riccati_map
from securetrack_cli.bound.solve import j_est_slice, j_est_points, grid_optimum
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.model.chain import mode_matrices, stationary_distribution, transition_matrix
from securetrack_cli.model.quadrotor import linear_model, output_matrix
from securetrack_cli.bound.reference import j_est_reference

PAPER = EstimationProblem.paper()


def j_est(p, q, alpha, wait, system=None):
    """J_est(p, q) at one point (the paper's system by default)."""
    system = PAPER if system is None else system
    return float(j_est_points(system, wait, alpha, np.array([p]), np.array([q]))[0])
A, _ = linear_model()


def dare_trace(v):
    return np.trace(scipy.linalg.solve_discrete_are(A.T, np.eye(12), np.eye(12), v))


@pytest.mark.parametrize("wait", [0, 1, 2, 5])
def test_all_gps_without_attack_is_the_dare(wait):
    for q in (0.01, 0.4, 1.0):
        assert j_est(0.0, q, 0.0, wait) == pytest.approx(dare_trace(np.eye(12)), rel=1e-9)
    assert dare_trace(np.eye(12)) == pytest.approx(19.97, abs=5e-3)  # the figure


def test_all_camera_d0_is_the_dare_with_v2():
    assert j_est(1.0, 0.0, 0.0, 0) == pytest.approx(dare_trace(4 * np.eye(12)), rel=1e-9)
    assert j_est(1.0, 0.0, 0.7, 0) == pytest.approx(32.84, abs=5e-3)


def test_never_measured_diverges():
    assert j_est(0.0, 1.0, 1.0, 0) == np.inf
    assert j_est(0.0, 0.3, 1.0, 2) == np.inf
    assert np.isnan(j_est(0.0, 0.0, 0.3, 0))


def test_riccati_map_matches_kalman_update():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(12, 12)); x = x @ x.T
    c = output_matrix(["x", "z", "yaw"]); r = np.diag([1.0, 2.0, 3.0])
    # covariance form: A (X - X C'(C X C' + R)^-1 C X) A' + W
    post = x - x @ c.T @ np.linalg.inv(c @ x @ c.T + r) @ c @ x
    np.testing.assert_allclose(riccati_map(x, A, np.eye(12), c, r), A @ post @ A.T + np.eye(12),
                               rtol=1e-10, atol=1e-8)


HARD = [(0.01, 0.5, 0.99, 0), (0.02, 0.02, 1.0, 2), (1.0, 1.0, 0.5, 1), (0.0, 0.7, 0.5, 1),
        (0.5, 0.0, 0.9, 2), (0.13, 0.87, 0.45, 0), (0.05, 0.95, 0.9, 3), (1.0, 0.01, 0.3, 0)]


@pytest.mark.parametrize("p,q,alpha,wait", HARD)
def test_production_equals_plain_reference_at_hard_points(p, q, alpha, wait):
    ref = j_est_reference(PAPER, p, q, alpha, wait)
    assert j_est(p, q, alpha, wait) == pytest.approx(ref, rel=1e-7)


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(0, 3))
@settings(max_examples=15, deadline=None)
def test_production_equals_plain_reference_random(p, q, alpha, wait):
    if p + q < 1e-3 or (p < 0.02 and alpha > 0.98):
        return  # p = q = 0 is undefined; near-never-measured points are the HARD list's job
    ref = j_est_reference(PAPER, p, q, alpha, wait)
    assert j_est(p, q, alpha, wait) == pytest.approx(ref, rel=1e-7)


def random_coupled_problem(seed, n=5, b=3):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n)); a *= 1.15 / max(abs(np.linalg.eigvals(a)))  # unstable
    w = rng.normal(size=(n, n)); w = w @ w.T + 0.5 * np.eye(n)
    c = rng.normal(size=(b, n))
    v1 = rng.normal(size=(b, b)); v1 = v1 @ v1.T + np.eye(b)
    return EstimationProblem(a, w, c, v1, 3 * v1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_path_on_non_decoupling_matrices(seed):
    prob = random_coupled_problem(seed)
    assert len(decouple(prob)) == 1  # falls back to the whole problem
    pts = [(0.2, 0.6, 0.3, 0), (0.5, 0.5, 0.8, 2), (0.9, 0.2, 0.1, 1), (0.1, 0.9, 0.6, 0)]
    for p, q, alpha, wait in pts:
        ref = j_est_reference(prob, p, q, alpha, wait)
        got = j_est_points(prob, wait, alpha, np.array([p]), np.array([q]))[0]
        if np.isinf(ref):
            assert np.isinf(got)
        else:
            assert got == pytest.approx(ref, rel=1e-7)


def test_unstable_system_diverges_where_measurements_are_too_rare():
    # scalar, |a| = 1.5: with too rare measurements E[Pi] is infinite (a^2 (1 - rate) > 1)
    prob = EstimationProblem(np.array([[1.5]]), np.eye(1), np.eye(1), np.eye(1), 4 * np.eye(1))
    ref_hi = j_est_reference(prob, 0.0, 1.0, 0.6, 0)   # 2.25 * 0.6 > 1: diverges
    ref_lo = j_est_reference(prob, 0.0, 1.0, 0.3, 0)   # 2.25 * 0.3 < 1: finite
    assert ref_hi == np.inf and np.isfinite(ref_lo)
    assert j_est(0.0, 1.0, 0.6, 0, prob) == np.inf
    assert j_est(0.0, 1.0, 0.3, 0, prob) == pytest.approx(ref_lo, rel=1e-7)


def test_scalar_closed_form_all_gps():
    # n = 1, p = 0: pi_1 = 1 - alpha, pi_2 = alpha; Y_1 = (1-a) g(Pbar), Y_2 = a (a^2 Pbar + w)
    # where Pbar = Y_1 + Y_2 and g(x) = a^2 x r / (x + r) + w; solve the scalar fixed point.
    a_, w, r, al = 1.2, 0.5, 2.0, 0.25
    prob = EstimationProblem(np.array([[a_]]), np.array([[w]]), np.eye(1), np.array([[r]]),
                             np.array([[9.0]]))
    # eq. (22) per mode: Y_j = sum_i p_ij pi_i g_j(Y_i / pi_i), with rows 1, 2 equal
    from scipy.optimize import brentq

    def resid(y1):
        x1 = y1 / (1 - al)
        g1 = lambda x: a_**2 * x * r / (x + r) + w
        # Y_2 solves Y_2 = al [(1-al) g0(x1) + Y_2-term]: g0(x) = a^2 x + w, linear in Y_2
        y2 = al * ((1 - al) * (a_**2 * x1 + w) + al * w) / (1 - al * a_**2)
        x2 = y2 / al
        return (1 - al) * ((1 - al) * g1(x1) + al * g1(x2)) - y1

    y1 = brentq(resid, 1e-9, 1e6)
    y2 = al * ((1 - al) * (a_**2 * y1 / (1 - al) + w) + al * w) / (1 - al * a_**2)
    assert j_est(0.0, 1.0, al, 0, prob) == pytest.approx(y1 + y2, rel=1e-9)


@pytest.mark.parametrize("wait", [0, 2])
def test_j_nondecreasing_in_alpha(wait):
    alphas = np.linspace(0, 1, 11)
    for p, q in [(0.0, 1.0), (0.3, 0.5), (0.7, 0.2), (0.95, 0.95)]:
        js = [j_est(p, q, a, wait) for a in alphas]
        assert all(j2 >= j1 * (1 - 1e-10) for j1, j2 in zip(js, js[1:])), js


def test_j_of_p0_is_constant_in_q_and_j_of_q0_constant_in_p():
    # one point per call: each is solved on its own (within one call the kernel solves
    # such points once and copies them, so a single call could not show this)
    qs = np.linspace(0.05, 1.0, 7)
    j = [j_est(0.0, q, 0.4, 1) for q in qs]
    np.testing.assert_allclose(j, j[0], rtol=1e-10)
    ps = np.linspace(0.05, 1.0, 7)
    j = [j_est(p, 0.0, 0.4, 1) for p in ps]
    np.testing.assert_allclose(j, j[0], rtol=1e-10)


def test_all_camera_nondecreasing_in_wait():
    js = [j_est(1.0, 0.0, 0.5, d) for d in range(6)]
    assert all(b > a for a, b in zip(js, js[1:])), js


def test_bound_at_fixed_point_satisfies_eq22_with_all_modes():
    # Recover all m mode matrices by plain iteration of eq. (22) from the production J and
    # check the residual of the full, unfolded eq. (22).
    p, q, alpha, wait = 0.4, 0.3, 0.6, 3
    P = transition_matrix(p, q, alpha, wait)
    pi = stationary_distribution(p, q, alpha, wait)
    cs, rs = mode_matrices(PAPER.c, PAPER.v_gps, PAPER.v_camera, wait)
    y = np.zeros((wait + 3, 12, 12))
    for _ in range(3000):
        y = np.array([sum(P[i, j] * pi[i] * riccati_map(y[i] / pi[i], A, PAPER.w, cs[j], rs[j])
                          for i in range(wait + 3) if P[i, j] > 0) for j in range(wait + 3)])
    assert np.trace(y.sum(0)) == pytest.approx(j_est(p, q, alpha, wait), rel=1e-9)


def test_grid_shape_and_nan_corner():
    g = np.linspace(0, 1, 5)
    j = j_est_slice(PAPER, 0, 0.3, g, g)
    assert j.shape == (5, 5)
    assert np.isnan(j[0, 0]) and np.isfinite(j[1:, :]).all() and np.isfinite(j[:, 1:]).all()


def test_optimum_ties_and_inf():
    p = np.array([0.0, 0.5, 1.0]); q = np.array([0.0, 0.5, 1.0])
    j = np.array([[np.nan, 3.0, 3.0], [5.0, 4.0, 6.0], [5.0, 7.0, 8.0]])
    assert grid_optimum(j, p, q) == (0.0, 1.0, 3.0)  # tie at p = 0: largest q
    j2 = np.array([[np.nan, 9.0, 9.0], [2.0, 4.0, 6.0], [2.0 * (1 + 1e-9), 7.0, 8.0]])
    assert grid_optimum(j2, p, q)[:2] == (1.0, 0.0)  # tie within 1e-7: largest p + q
    assert grid_optimum(np.full((3, 3), np.inf), p, q)[2] == np.inf
    assert np.isnan(grid_optimum(np.full((3, 3), np.inf), p, q)[0])


def test_paper_optima_regimes():
    g = np.linspace(0, 1, 21)
    for wait in (0, 2):
        p0, q0, _ = grid_optimum(j_est_slice(PAPER, wait, 0.0, g, g), g, g)
        assert (p0, q0) == (0.0, 1.0)   # no attack: always GPS
        p1, q1, _ = grid_optimum(j_est_slice(PAPER, wait, 1.0, g, g), g, g)
        assert (p1, q1) == (1.0, 0.0)   # GPS always jammed: always camera


def small_noise_problem():
    # physically sized noises (configs/nonlinear-demo.yaml): Newton starts far from the
    # fixed point (first certified gains are tiny), so its early steps are not quadratic
    w = np.diag([1e-2, 1e-2, 1e-2, 1e-6, 1e-6, 1e-6] * 2)
    return EstimationProblem(A, w, np.eye(12), 1e-2 * np.eye(12), 4e-2 * np.eye(12))


def test_cold_start_far_from_fixed_point_is_not_stopped_early():
    prob = small_noise_problem()
    for v, (p, q) in ((prob.v_camera, (1.0, 0.0)), (prob.v_gps, (0.0, 1.0))):
        dare = np.trace(scipy.linalg.solve_discrete_are(A.T, np.eye(12), prob.w, v))
        # one point per call: no warm start
        assert j_est(p, q, 0.0, 0, prob) == pytest.approx(dare, rel=1e-9)
    for p, q, alpha, wait in [(0.3, 0.6, 0.4, 0), (0.7, 0.2, 0.9, 2), (0.05, 0.9, 0.2, 1)]:
        ref = j_est_reference(prob, p, q, alpha, wait, tol=1e-12)
        assert j_est(p, q, alpha, wait, prob) == pytest.approx(ref, rel=1e-7)
    # the same points in one call (warm starts between unrelated points) agree too
    pts = np.array([[1.0, 0.0], [0.0, 1.0], [0.3, 0.6], [1.0, 0.0]])
    got = j_est_points(prob, 0, 0.4, pts[:, 0], pts[:, 1])
    one = [j_est(p, q, 0.4, 0, prob) for p, q in pts]
    np.testing.assert_allclose(got, one, rtol=1e-9)


@pytest.mark.parametrize("config, kernel, derivatives", [
    (None, "paper", True),
    ({"name": "bursty", "attack": {"model": "bursty", "correlation": 0.5}}, "general", True),
    ("configs/realistic.yaml", "general", True),
    ("configs/three-sensors.yaml", "general", True),
])
def test_capabilities_name_the_kernel_that_solves_the_system(config, kernel, derivatives):
    """capabilities() names the paper kernel exactly where the system has the paper's
    structure (paper_matrices()), the general one elsewhere; compiled derivatives for every
    shipped system (the general kernel's adjoint takes any number of sensors)."""
    import securetrack_cli as st_
    from securetrack_cli.bound.solve import capabilities

    system = st_.load_scenario(config).system()
    can = capabilities(system)
    assert (can.kernel, can.compiled_derivatives) == (kernel, derivatives)
    assert (system.paper_matrices() is not None) == (kernel == "paper")
    with pytest.raises(Exception):
        can.kernel = "other"  # frozen


def test_sparse_lu_equals_the_dense_one_bit_for_bit():
    """lu_solve_sparse skips only exact zeros: on block-sparse systems like the general
    kernel's (a band of blocks and a closing column, with zeros inside the blocks, and a
    row swap forced by a zero pivot) it gives lu_solve's solution bit for bit, which
    solves the system (numpy's solve to 1e-12); a singular matrix is refused by both."""
    from numba import njit

    from securetrack_cli.bound.kernels.common import lu_solve, lu_solve_sparse

    @njit(cache=False)
    def both(m, v):
        m1, v1, m2, v2 = m.copy(), v.copy(), m.copy(), v.copy()
        work = np.zeros((3, m.shape[0]), dtype=np.int64)
        return lu_solve(m1, v1), v1, lu_solve_sparse(m2, v2, work), v2

    rng = np.random.default_rng(3)
    nb, s = 9, 6
    pattern = np.eye(nb, dtype=bool) | np.eye(nb, k=-1, dtype=bool)
    pattern[:2, -1] = True
    for trial in range(5):
        m = np.kron(pattern, np.ones((s, s))) * rng.uniform(-0.3, 0.3, (nb * s, nb * s))
        m *= rng.random(m.shape) < 0.6  # zeros inside the blocks too
        m += np.eye(nb * s)
        if trial == 0:
            m[0, 0] = 0.0  # a zero pivot: the first column's row swap
        v = rng.normal(size=(nb * s, 2))
        ok1, x1, ok2, x2 = both(m, v)
        assert ok1 and ok2
        assert np.array_equal(x1, x2)
        np.testing.assert_allclose(x2, np.linalg.solve(m, v), rtol=1e-12, atol=1e-12)
    m[:, 3] = 0.0
    assert not both(m, v)[0] and not both(m, v)[2]
    m = np.kron(pattern, np.ones((s, s))) * rng.uniform(-0.3, 0.3, (nb * s, nb * s))
    m += np.eye(nb * s)
    m[7, 1] = np.nan  # a NaN multiplier: it reaches every entry of its row, zeros too
    ok1, x1, ok2, x2 = both(m, v)
    assert ok1 == ok2 and np.array_equal(x1, x2, equal_nan=True)
