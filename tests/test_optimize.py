"""The optimizer (securetrack_cli.optimize): parametrisation, usage, refinement, certificate,
boundaries. Real-bound checks use a few slices of the paper's Fig. 2 scenario; the
references are independent: scipy's bounded scalar minimiser, fine local grids evaluated
by the bound directly, the closed-form stationary distribution of eq. (5)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from securetrack_cli.policy import box
from securetrack_cli.workflows import optimize as optimize_flow
from securetrack_cli.policy import regimes
from securetrack_cli.policy import search
from securetrack_cli.bound.solve import j_est_slice, j_est_points, grid_optimum
from securetrack_cli.model.chain import stationary_distribution
from securetrack_cli.scenario.load import default_scenario


@pytest.fixture(scope="module")
def scenario():
    return default_scenario()


@pytest.fixture(scope="module")
def ev(scenario):
    return optimize_flow.evaluator_for(scenario)


# --------------------------------------------------------------------------- policies


def test_box_is_p_q_for_two_sensors():
    x = np.array([[0.3, 0.7], [0.0, 1.0], [1.0, 0.0]])
    pol = box.policy_from_box(x, 2)
    want = np.array([[[1 - p, p], [q, 1 - q]] for p, q in x])
    np.testing.assert_array_equal(pol, want)
    np.testing.assert_allclose(box.box_from_policy(pol), x)


@pytest.mark.parametrize("n", [3, 4])
def test_stick_breaking_is_onto_row_stochastic_matrices(n):
    rng = np.random.default_rng(1)
    pol = rng.dirichlet(np.ones(n), size=(50, n))
    x = box.box_from_policy(pol)
    assert x.shape == (50, n * (n - 1)) and x.min() >= 0 and x.max() <= 1
    np.testing.assert_allclose(box.policy_from_box(x, n), pol, atol=1e-12)
    back = box.policy_from_box(rng.random((50, n * (n - 1))), n)
    np.testing.assert_allclose(back.sum(-1), 1.0)
    assert back.min() >= 0


@pytest.mark.parametrize("wait", [0, 2])
def test_usage_is_the_stationary_share_of_eq5(wait):
    p = np.array([0.3, 1.0, 0.0, 0.05, 1.0])
    q = np.array([0.6, 1.0, 0.7, 0.0, 0.0])
    pol = box.policy_from_box(np.stack([p, q], -1), 2)
    use = regimes.sensor_usage(pol, [0, wait])
    pi = stationary_distribution(p, q, 0.37, wait)  # modes of eq. (5): GPS = modes 1, 2
    np.testing.assert_allclose(use[:, 0], pi[:, 0] + pi[:, 1], atol=1e-12)
    np.testing.assert_allclose(use.sum(-1), 1.0)
    assert np.all(np.isnan(regimes.sensor_usage(np.eye(2), [0, wait])))  # p = q = 0


def test_regime_codes_for_two_sensors():
    cases = {(0.0, 1.0): 1, (0.0, 0.3): 1, (1.0, 0.0): 2, (0.4, 0.0): 2, (1.0, 1.0): 7,
             (0.3, 1.0): 3, (1.0, 0.5): 3}
    for (p, q), code in cases.items():
        pol = box.policy_from_box(np.array([p, q]), 2)
        assert regimes.regime_code(pol, regimes.sensor_usage(pol, [0, 1]), 1.0) == code, (p, q)
    assert regimes.regime_code(pol, regimes.sensor_usage(pol, [0, 1]), np.inf) == regimes.REGIME_NONE
    names = regimes.regime_names(2)
    assert set(names) == {0, 1, 2, 3, 7}


# --------------------------------------------------------------------------- refinement


def _f(fun, n=2):
    return lambda x: np.array([fun(r) for r in np.atleast_2d(x)])


def test_pattern_search_finds_a_kinked_interior_minimum():
    # not differentiable at the optimum (|.| kink), minimum off every stencil point
    f = _f(lambda x: abs(x[0] - 0.3141593) + 3 * (x[1] - 0.7182818) ** 2 + 2.0)
    x, fx = search.pattern_search(f, np.array([0.9, 0.1]), f(np.array([0.9, 0.1]))[0], 0.05)
    np.testing.assert_allclose(x, [0.3141593, 0.7182818], atol=1e-6)


def test_pattern_search_treats_inf_and_nan_as_worse():
    def fun(x):
        if x[0] > 0.6:
            return np.inf
        if x[1] < 0.05:
            return np.nan
        return (x[0] - 0.6) ** 2 + (x[1] - 0.05) ** 2 + 1.0

    f = _f(fun)
    x, fx = search.pattern_search(f, np.array([0.1, 0.9]), fun([0.1, 0.9]), 0.05)
    assert np.isfinite(fx)
    np.testing.assert_allclose(x, [0.6, 0.05], atol=1e-6)


def test_three_sensor_path_finds_an_interior_policy():
    """The N >= 3 code path (stick-breaking box, compass stencil in 6 dimensions, random
    starts) on a synthetic J with a known interior minimiser P0 and a +inf region."""
    p0 = np.array([[0.2, 0.5, 0.3], [0.6, 0.1, 0.3], [0.25, 0.25, 0.5]])

    def evaluate(pol):
        pol = np.asarray(pol)
        j = 5.0 + np.sum((pol - p0) ** 2, axis=(1, 2))
        return np.where(pol[:, 0, 0] > 0.9, np.inf, j)

    res = search.optimize_slice(evaluate, 3)
    np.testing.assert_allclose(res.policy, p0, atol=2e-6)
    assert res.J <= 5.0 + 1e-10
    assert not res.active.any()


def test_three_sensor_boundary_optimum_is_certified():
    """J decreasing in P[1, 2] and P[2, 3] and otherwise smooth: the optimum puts both at
    their upper limit; the certificate names those bounds with positive multipliers."""
    def evaluate(pol):
        pol = np.asarray(pol)
        return (10.0 - pol[:, 0, 1] - 2 * pol[:, 1, 2] + (pol[:, 2, 0] - 0.4) ** 2
                + (pol[:, 2, 1] - 0.3) ** 2)

    res = search.optimize_slice(evaluate, 3)
    assert res.policy[0, 1] == pytest.approx(1.0, abs=1e-9)
    assert res.policy[1, 2] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(res.policy[2], [0.4, 0.3, 0.3], atol=2e-6)
    names = box.coordinate_names(3)
    k01 = names.index("u[1,2]")
    k12 = names.index("u[2,3]")
    assert res.active[k01] == 2 and res.multiplier[k01] == pytest.approx(1.0, rel=1e-3)
    # u[2,3] is the second stick of row 2 (after P[2,1]); at P[2,1] = 0 it is P[2,3]
    assert res.active[k12] == 2 and res.multiplier[k12] == pytest.approx(2.0, rel=1e-3)


# --------------------------------------------------------------------------- the real bound

#: A reduced Fig. 2: slices across the regimes, the grid of the paper at step 0.05.
SLICES = [(0, 0.2), (0, 0.38), (0, 0.385), (0, 0.8), (1, 0.55), (2, 0.63)]
GRID = np.round(np.linspace(0.0, 1.0, 21), 12)


SEARCHES = ["pattern", "gradient"]


@pytest.fixture(scope="module")
def solved(scenario):
    """Every slice of SLICES from the same start grid, by both searches."""
    problem = scenario.system()
    out = {}
    for name in SEARCHES:
        ev = optimize_flow.evaluator_for(scenario, search=name)
        for d, a in SLICES:
            jg = j_est_slice(problem, d, a, GRID, GRID, scenario.tol, scenario.max_iter)
            out[name, d, a] = (jg, ev.optimum(d, a, jg, GRID, GRID))
    return out


@pytest.mark.parametrize("how", SEARCHES)
@pytest.mark.parametrize("d, a", SLICES)
def test_never_worse_than_the_grid(solved, scenario, how, d, a):
    jg, res = solved[how, d, a]
    ps, qs, js = grid_optimum(jg, GRID, GRID)
    assert res.J <= js * (1 + 1e-12)
    # J* is the bound at the reported policy (not a stale value)
    again = j_est_points(scenario.system(), d, a, res.x[:1], res.x[1:], 1e-12)[0]
    assert again == pytest.approx(res.J, rel=1e-12)
    if (ps, qs) in ((0.0, 1.0), (1.0, 0.0), (1.0, 1.0)) and \
            (tuple(res.x) in ((0.0, 1.0), (1.0, 0.0), (1.0, 1.0))):
        assert res.J == pytest.approx(js, rel=1e-9)  # a grid corner: the grid was right


@pytest.mark.parametrize("how", SEARCHES)
def test_grid_corners_are_kept_with_their_certificate(solved, how):
    _jg, res = solved[how, 0, 0.2]  # all-GPS
    assert tuple(res.x) == (0.0, 1.0)
    assert res.active.tolist() == [1, 2]
    assert res.multiplier[0] > 0 and res.multiplier[1] == 0.0  # q: J(0, q) flat in q
    _jg, res = solved[how, 0, 0.8]  # all-camera
    assert tuple(res.x) == (1.0, 0.0)
    assert res.multiplier[1] > 0 and res.multiplier[0] == 0.0


@pytest.mark.parametrize("how", SEARCHES)
@pytest.mark.parametrize("d, a", [(0, 0.38), (1, 0.55)])
def test_transition_optimum_agrees_with_fine_grid_and_scipy(solved, scenario, how, d, a):
    """In the transition region the optimum is p* inside (0, 1) with q* = 1 active: a fine
    local grid (step 1e-4) around it and scipy's bounded Brent on the active face agree."""
    _jg, res = solved[how, d, a]
    assert res.active.tolist() == [0, 2] and res.multiplier[1] > 0
    problem = scenario.system()
    fine_p = np.clip(res.x[0] + 1e-4 * np.arange(-10, 11), 0, 1)
    fine_q = np.clip(1.0 - 1e-4 * np.arange(0, 11), 0, 1)
    jf = j_est_slice(problem, d, a, fine_p, fine_q, 1e-12, scenario.max_iter)
    assert res.J <= jf.min() * (1 + 1e-13)
    assert jf.min() - res.J <= 1e-7 * res.J  # within the grid's step^2 of the optimum
    line = minimize_scalar(
        lambda p: j_est_points(problem, d, a, np.array([p]), np.array([1.0]), 1e-13)[0],
        bounds=(res.x[0] - 0.01, res.x[0] + 0.01), method="bounded",
        options={"xatol": 1e-10})
    assert res.x[0] == pytest.approx(line.x, abs=1e-6)  # Brent on J: J's noise limits it
    assert res.J <= line.fun * (1 + 1e-12)


@pytest.mark.parametrize("d, a", SLICES)
def test_the_two_searches_agree(solved, scenario, d, a):
    """Descent on the exact gradient and the pattern search: the same J* (1e-9), the same
    class, and the descent's KKT multipliers (exact one-sided derivatives) equal
    second-order one-sided differences of J at every active bound."""
    waits = optimize_flow.sensor_waits(scenario, d)
    (_, pat), (_, grad) = solved["pattern", d, a], solved["gradient", d, a]
    assert grad.J == pytest.approx(pat.J, rel=1e-9)
    assert regimes.regime_of(grad, waits) == regimes.regime_of(pat, waits)
    np.testing.assert_array_equal(grad.active, pat.active)
    problem = scenario.system()
    h = 1e-5
    for k in np.flatnonzero(grad.active):
        inward = 1.0 if grad.active[k] == 1 else -1.0
        pts = np.repeat(grad.x[None, :], 3, axis=0)
        pts[:, k] += inward * h * np.arange(3)
        j0, j1, j2 = j_est_points(problem, d, a, pts[:, 0], pts[:, 1], 1e-13)
        slope = (-3 * j0 + 4 * j1 - j2) / (2 * h)
        assert grad.multiplier[k] == pytest.approx(slope, rel=1e-5, abs=1e-9 * grad.J)
    for k in np.flatnonzero(grad.active == 0):  # interior: stationary
        assert np.isnan(grad.multiplier[k])
        g = ev_gradient(scenario, d, a, grad.x)
        assert abs(g[k]) <= 1e-9 * grad.J


def ev_gradient(scenario, d, a, x):
    ev = optimize_flow.evaluator_for(scenario, search="gradient")
    return ev.gradient_at(d, a)(x[None, :])[1][0]


# --------------------------------------------------------------------------- boundaries


def test_locate_boundary_brackets_a_step():
    a_lo, a_hi, r_lo, r_hi = regimes.locate_boundary(lambda a: 1 if a < 0.4123456 else 3,
                                                 0.4, 0.5, 1, 3)
    assert a_hi - a_lo <= 1e-6 and a_lo < 0.4123456 <= a_hi and (r_lo, r_hi) == (1, 3)
    # a third regime on the way: the first change above lo is located
    cls = lambda a: 1 if a < 0.42 else (3 if a < 0.43 else 7)  # noqa: E731
    a_lo, a_hi, r_lo, r_hi = regimes.locate_boundary(cls, 0.4, 0.5, 1, 7)
    assert a_lo < 0.42 <= a_hi and (r_lo, r_hi) == (1, 3)


def test_real_boundary_bracket_holds_a_class_change(scenario, ev):
    """All-GPS -> mixed at D = 0: both ends of the bracket, re-solved independently from
    the own coarse grid, have the two regimes; J* is continuous across it."""
    waits = optimize_flow.sensor_waits(scenario, 0)
    lo = search.optimize_slice(ev.at(0, 0.375), 2)
    hi = search.optimize_slice(ev.at(0, 0.377), 2)
    r_lo, r_hi = regimes.regime_of(lo, waits), regimes.regime_of(hi, waits)
    assert (r_lo, r_hi) == (1, 3)
    (b,) = regimes.bisect_boundary(ev, waits, 0, 0.375, 0.377, lo.x, hi.x, r_lo, r_hi, lo.J, hi.J)
    assert b.alpha_hi - b.alpha_lo <= 1e-6 and 0.375 < b.alpha_lo < b.alpha_hi < 0.377
    again_lo = search.optimize_slice(ev.at(0, b.alpha_lo), 2)
    again_hi = search.optimize_slice(ev.at(0, b.alpha_hi), 2)
    assert regimes.regime_of(again_lo, waits) == 1 and regimes.regime_of(again_hi, waits) == 3
    # continuity: J* changes by about slope * width across the bracket (slope ~ 60 here)
    assert abs(again_hi.J - again_lo.J) <= 100 * (b.alpha_hi - b.alpha_lo)
    assert b.J_lo == pytest.approx(again_lo.J, rel=1e-12)
    # at the boundary the transition is continuous: p* is still small just above it
    assert 0 < again_hi.x[0] < 1e-2


def test_j_star_is_continuous_in_alpha(ev):
    """J* on a fine alpha grid across the D = 0 transitions: steps bounded by the slope."""
    alphas = np.linspace(0.370, 0.392, 12)
    js = np.array([search.optimize_slice(ev.at(0, a), 2).J for a in alphas])
    slopes = np.diff(js) / np.diff(alphas)
    assert np.all(slopes > 0)  # more jamming never helps
    assert slopes.max() < 3 * np.median(slopes)  # no jump anywhere


def test_descent_leaves_a_corner_on_a_flat_bound():
    """nonlinear-demo, D = 2, just below its mixed -> all-camera change: J moves by 5e-13
    relative between the corner (1, 0) and the optimum q* = 2.1e-5, and the one-sided
    dJ/dq at the corner is only -1e-8. The descent must not stop at the corner (a
    decrease test at the solver's noise did): the pattern search's J or better, mixed."""
    from pathlib import Path

    from securetrack_cli.scenario.load import load_config

    scenario = load_config(Path(__file__).resolve().parents[1] / "configs/nonlinear-demo.yaml")
    waits = optimize_flow.sensor_waits(scenario, 2)
    grad = optimize_flow.evaluator_for(scenario, search="gradient").optimum(2, 0.7325492)
    pat = optimize_flow.evaluator_for(scenario, search="pattern").optimum(2, 0.7325492)
    assert regimes.regime_of(grad, waits) == regimes.regime_of(pat, waits) == 3
    assert grad.J <= pat.J * (1 + 1e-15)
    assert grad.x[1] == pytest.approx(pat.x[1], rel=0.1)  # pattern's q* is within 1e-6
    assert abs(grad.gradient[1]) <= 1e-12 * grad.J        # stationary in q
