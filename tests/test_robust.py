"""Robust policies (robust.py): monotonicity in alpha, worst case, minimax regret."""
from pathlib import Path

import numpy as np
import pytest

from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.policy import robust

SCALAR = EstimationProblem(np.array([[0.9]]), np.eye(1), np.eye(1), np.eye(1),
                                 4.0 * np.eye(1))


@pytest.fixture(scope="module")
def scalar():
    j = robust.two_sensor_j(SCALAR, 0)
    return j, robust.OptimalCost(j)


@pytest.fixture(scope="module")
def wide(scalar):
    """The minimax-regret policy over [0.1, 0.9] (seconds to find: computed once)."""
    j, oc = scalar
    return robust.minimax_regret(j, 0.1, 0.9, optimum=oc)


@pytest.mark.parametrize("wait", [0, 2])
def test_j_is_non_decreasing_in_alpha_for_every_policy(wait):
    """The property the worst case rests on, on the paper's scenario: a grid of policies x
    alphas; J may only grow with alpha (to the solver's tolerance), +inf stays +inf."""
    ax = np.linspace(0.0, 1.0, 6)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    keep = (pp + qq) > 0
    p, q = pp[keep], qq[keep]
    alphas = np.linspace(0.0, 1.0, 21)
    jj = np.stack([bound.j_est_points(EstimationProblem.paper(), wait, a, p, q, 1e-10)
                   for a in alphas], axis=1)
    assert np.isfinite(jj[:, 0]).all()
    with np.errstate(invalid="ignore"):
        rel = (jj[:, 1:] - jj[:, :-1]) / np.abs(jj[:, :-1])
    both = np.isfinite(jj[:, 1:]) & np.isfinite(jj[:, :-1])
    assert np.all(rel[both] >= -1e-8)
    assert not np.any(np.isinf(jj[:, :-1]) & np.isfinite(jj[:, 1:]))
    assert np.any(rel[both] > 1e-3)  # and it does grow somewhere: the check has teeth


def test_optimal_cost_is_no_worse_than_a_dense_grid(scalar):
    j, oc = scalar
    ax = np.linspace(0.0, 1.0, 101)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    for a in (0.0, 0.35, 0.55, 1.0):
        p, q, js = oc(a)
        dense = np.nanmin(j(pp, qq, a))
        assert js <= dense * (1 + 1e-12)
        assert js == pytest.approx(float(j(np.array([p]), np.array([q]), a)[0]), rel=1e-12)


def test_worst_case_is_the_optimum_at_high(scalar):
    j, oc = scalar
    wc = robust.worst_case(j, 0.2, 0.7, oc)
    assert wc.monotone_violation <= 1e-9
    p, q, jh = oc(0.7)
    assert (wc.p, wc.q) == (p, q)
    assert wc.J_worst == pytest.approx(jh, rel=1e-12)
    # no policy of a dense grid has a smaller max over a dense alpha grid
    ax = np.linspace(0.0, 1.0, 41)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    worst = np.max(np.stack([j(pp, qq, a) for a in np.linspace(0.2, 0.7, 26)]), axis=0)
    assert wc.J_worst <= np.nanmin(worst) * (1 + 1e-9)


@pytest.mark.slow
def test_minimax_regret_beats_a_dense_grid_search(scalar, wide):
    """The dense yardstick: 41 x 41 policies x 26 alphas, regret against the same J*;
    its winner, evaluated over continuous alpha like ours, is not better than ours."""
    j, oc = scalar
    low, high = 0.1, 0.9
    res = wide
    assert res.regret >= 0.0
    alphas = np.linspace(low, high, 26)
    jstar = np.array([oc(a)[2] for a in alphas])
    ax = np.linspace(0.0, 1.0, 41)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    with np.errstate(invalid="ignore"):
        reg = np.max(np.stack([j(pp, qq, a) / js - 1 for a, js in zip(alphas, jstar)]), axis=0)
    reg = np.where(np.isnan(reg), np.inf, reg)
    i = np.unravel_index(np.argmin(reg), reg.shape)
    grid_cont, _ = robust.max_regret(j, oc, pp[i], qq[i], low, high)
    assert res.regret <= grid_cont + 1e-9
    # the reported regret is the max over alpha: no dense alpha shows more
    mine = np.array([float(j(np.array([res.p]), np.array([res.q]), a)[0]) for a in alphas])
    assert res.regret >= np.max(mine / jstar - 1) - 1e-12
    jw = float(j(np.array([res.p]), np.array([res.q]), res.alpha_worst)[0])
    assert res.regret == pytest.approx(jw / oc(res.alpha_worst)[2] - 1, abs=1e-12)
    assert low <= res.alpha_worst <= high


def test_minimax_regret_on_a_short_interval_beats_a_dense_search(scalar):
    """[0.3, 0.5] (regret 0.8 %, p* inside (0, 1)), with a coarse start of the search so
    the test is not slow: against 26 x 26 policies x 11 alphas, regret against the same J*."""
    j, oc = scalar
    low, high = 0.3, 0.5
    res = robust.minimax_regret(j, low, high, optimum=oc, n_alpha=9, points=21, starts=2)
    assert 0.0 < res.p < 1.0
    alphas = np.linspace(low, high, 11)
    jstar = np.array([oc(a)[2] for a in alphas])
    ax = np.linspace(0.0, 1.0, 26)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    with np.errstate(invalid="ignore"):
        reg = np.max(np.stack([j(pp, qq, a) / js - 1 for a, js in zip(alphas, jstar)]), axis=0)
    reg = np.where(np.isnan(reg), np.inf, reg)
    # ours, its max over continuous alpha, against the grid winner's max over 11 alphas
    # only (a lower bound of its continuous max): ours is better all the same
    assert 0.0 < res.regret <= np.min(reg)
    mine = np.array([float(j(np.array([res.p]), np.array([res.q]), a)[0]) for a in alphas])
    assert res.regret >= np.max(mine / jstar - 1) - 1e-12
    assert low <= res.alpha_worst <= high


def test_regret_is_zero_on_a_point_interval(scalar):
    j, oc = scalar
    for a in (0.3, 0.8):
        res = robust.minimax_regret(j, a, a, optimum=oc)
        assert 0.0 <= res.regret <= 1e-8
        assert res.alpha_worst == a
        jj = float(j(np.array([res.p]), np.array([res.q]), a)[0])
        assert jj <= oc(a)[2] * (1 + 1e-8)


@pytest.mark.slow
def test_regret_grows_with_the_interval(scalar, wide):
    j, oc = scalar
    small = robust.minimax_regret(j, 0.3, 0.5, optimum=oc)
    assert 0 < small.regret < wide.regret


def test_bad_interval():
    with pytest.raises(ValueError):
        robust.worst_case(lambda p, q, a: np.ones_like(p), 0.6, 0.5)
    with pytest.raises(ValueError):
        robust.minimax_regret(lambda p, q, a: np.ones_like(p), -0.1, 0.5)


# --------------------------------------------------------------------------- file and figure


def test_robust_layout_round_trip_and_damage(tmp_path):
    import h5py

    from securetrack_cli.data.optimize import RobustData
    from securetrack_cli.errors import UserError
    from securetrack_cli.store.optimize import read_robust, write_robust

    rob = RobustData(wait=np.array([0, 1]), low=0.1, high=0.85, p=np.array([1.0, 0.5]),
                     q=np.array([0.70, 0.9]), regret=np.array([0.24, 0.3]),
                     alpha_worst=np.array([0.1, 0.85]), worst_p=np.array([1.0, 1.0]),
                     worst_q=np.array([0.0, 0.0]), J_worst=np.array([32.8, 47.3]))
    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        write_robust(f.create_group("optimize"), rob)
    with h5py.File(path, "r") as f:
        data = read_robust(f["optimize/robust"], path)
        assert f["optimize/robust/p"].dims[0][0].name == "/optimize/robust/wait"
        assert f["optimize/robust/worst_case/J_worst"].dims[0][0].name == "/optimize/robust/wait"
    assert (data.low, data.high) == (0.1, 0.85)
    for name in ("wait", "p", "q", "regret", "alpha_worst", "worst_p", "worst_q", "J_worst"):
        np.testing.assert_array_equal(getattr(data, name), getattr(rob, name))
    with h5py.File(path, "r+") as f:
        f["optimize/robust/regret"][0] = 0.0
    with h5py.File(path, "r") as f, pytest.raises(UserError, match="checksum"):
        read_robust(f["optimize/robust"], path)
    with h5py.File(tmp_path / "bad.h5", "w") as f, pytest.raises(ValueError):
        write_robust(f.create_group("optimize"),
                     RobustData(**{**rob.__dict__, "wait": np.array([0])}))


def test_robust_figure_draws_the_curves():
    from securetrack_cli.plots.optimize import fig_robust

    a = np.linspace(0, 1, 11)
    fig = fig_robust(a, 1 + a, {"minimax regret": 2 + a, "worst case": 3 + a}, 0.2, 0.7, 0)
    ax = fig.axes[0]
    js = [ln for ln in ax.get_lines() if ln.get_gid() == "J_star"][0]
    np.testing.assert_array_equal(js.get_ydata(), 1 + a)
    labels = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_array_equal(labels["worst case"].get_ydata(), 3 + a)


def test_robust_from_a_sweep_matches_brute_force(tmp_path, capsys):
    """The robust policies on a sweep's J cube (the grid answer of ``optimize --sweep S
    --robust``) equal a brute-force loop over the cube."""
    from clikit import run, write

    from securetrack_cli.scenario.load import load_config
    from securetrack_cli.store.files import read_sweep
    from securetrack_cli.workflows import defences

    cfg = write(tmp_path / "g.yaml", "name: g\nwait: [0, 1]\nalpha: [0.0, 0.2, 0.4, 0.6]\n"
                "grid:\n  p: {start: 0.0, stop: 1.0, step: 0.25}\n"
                "  q: {start: 0.0, stop: 1.0, step: 0.25}\n")
    sweep_path = tmp_path / "g.h5"
    rc, _, se = run(capsys, "sweep", cfg, "-o", sweep_path, "-q", "-j", "1", "--no-cache")
    assert rc == 0, se
    s = read_sweep(sweep_path)
    got = defences.robust_policies(load_config(cfg), 0.2, 0.6, s)
    for i in range(len(s.wait)):
        best = (np.inf, None)
        worst = (np.inf, None)
        for a in range(len(s.p)):
            for b in range(len(s.q)):
                if s.p[a] + s.q[b] == 0:
                    continue
                reg = max(s.J[i, k, a, b] / s.J_star[i, k] - 1 for k in (1, 2, 3))
                wj = max(s.J[i, k, a, b] for k in (1, 2, 3))
                if reg < best[0]:
                    best = (reg, (s.p[a], s.q[b]))
                if wj < worst[0]:
                    worst = (wj, (s.p[a], s.q[b]))
        assert got.regret[i] == pytest.approx(best[0], rel=1e-12)
        assert (got.p[i], got.q[i]) == best[1]
        assert got.J_worst[i] == pytest.approx(worst[0], rel=1e-12)
        # worst case = the grid optimum at HIGH (J non-decreasing in alpha)
        assert got.J_worst[i] == pytest.approx(s.J_star[i, 3], rel=1e-12)
    assert got.curves is not None and got.curves["alpha"].shape == (2, 3)


def test_optimize_robust_writes_both_groups_in_one_file(isolated, capsys):
    """`securetrack optimize --sweep S --robust LOW:HIGH`: /optimize and /optimize/robust in
    the optimize file; the robust policy is the sweep grid's minimax-regret policy."""
    from clikit import run, write

    from securetrack_cli.store.files import read_optimize, read_sweep

    cfg = write("s.yaml", "name: rob\nwait: [0]\nalpha: [0.1, 0.3, 0.5]\n"
                          "grid:\n  p: {start: 0.0, stop: 1.0, step: 0.25}\n"
                          "  q: {start: 0.0, stop: 1.0, step: 0.25}\n")
    rc, so, se = run(capsys, "sweep", cfg, "-q", "-j", "1", "--cache-dir", "cache")
    assert rc == 0, se
    rc, so, se = run(capsys, "optimize", cfg, "--sweep", "results/rob.h5", "--robust",
                     "0.1:0.5", "-q", "-j", "1", "--cache-dir", "cache")
    assert rc == 0, se
    o = read_optimize("results/rob-optimize.h5")
    r = o.robust
    assert o.J_star.shape == (1, 3) and (r.low, r.high) == (0.1, 0.5)
    s = read_sweep("results/rob.h5")
    best = min((max(s.J[0, k, a, b] / s.J_star[0, k] - 1 for k in range(3)), a, b)
               for a in range(len(s.p)) for b in range(len(s.q)) if s.p[a] + s.q[b] > 0)
    assert r.regret[0] == pytest.approx(best[0], rel=1e-12)
    assert (r.p[0], r.q[0]) == (s.p[best[1]], s.q[best[2]])
    rc, so, se = run(capsys, "show", "results/rob-optimize.h5", "--check")
    assert rc == 0 and "robust     alpha in [0.1, 0.5]" in so and "optimize   D [0]" in so, se
    rc, so, se = run(capsys, "plot", "results/rob-optimize.h5", "-o", "figs")
    assert rc == 0, se
    made = {p.name for p in Path("figs").iterdir()}
    assert {"robust-D0.png", "optimize-fig2-D0.png"} <= made, made
