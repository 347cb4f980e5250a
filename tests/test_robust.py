"""Robust policies (robust.py): monotonicity in alpha, worst case, minimax regret."""
from pathlib import Path

import numpy as np
import pytest

from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.policy import robust

SCALAR = EstimationProblem(np.array([[0.9]]), np.eye(1), np.eye(1), np.eye(1),
                                 4.0 * np.eye(1))


def _bound(system, wait=0):
    from securetrack_cli.policy.evaluator import PolicyEvaluator

    return robust.RegretBound(PolicyEvaluator(system, 2, 1e-12, 100_000, "gradient"), wait)


@pytest.fixture(scope="module")
def scalar():
    return _bound(SCALAR)


def _j(bound, a, pp, qq):
    """J on a policy grid, a plain loop-free reference through the bound (NaN as +inf)."""
    return bound.values(a, np.stack([pp.ravel(), qq.ravel()], axis=1)).reshape(pp.shape)


@pytest.fixture(scope="module")
def wide(scalar):
    """The minimax-regret policy over [0.1, 0.9]."""
    return robust.minimax_regret(scalar, 0.1, 0.9)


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


def test_the_optimum_and_its_alpha_slope_against_a_dense_grid(scalar):
    """J* is no worse than a 101 x 101 grid; dJ*/dalpha (the envelope theorem) matches a
    central difference of J* itself."""
    ax = np.linspace(0.0, 1.0, 101)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    for a in (0.0, 0.35, 0.55, 1.0):
        x, js = scalar.optimum(a)
        assert js <= np.min(_j(scalar, a, pp, qq)) * (1 + 1e-12)
        assert js == pytest.approx(float(scalar.values(a, x[None])[0]), rel=1e-12)
    h = 1e-4
    for a in (0.35, 0.55):
        fd = (scalar.optimum(a + h)[1] - scalar.optimum(a - h)[1]) / (2 * h)
        assert scalar.optimum_slope(a) == pytest.approx(fd, rel=1e-5)


def test_worst_case_is_the_optimum_at_high(scalar):
    wc = robust.worst_case(scalar, 0.2, 0.7)
    assert wc.monotone_violation <= 1e-9
    x, jh = scalar.optimum(0.7)
    assert (wc.p, wc.q) == tuple(x)
    assert wc.J_worst == pytest.approx(jh, rel=1e-12)
    # no policy of a dense grid has a smaller max over an alpha grid
    ax = np.linspace(0.0, 1.0, 26)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    worst = np.max(np.stack([_j(scalar, a, pp, qq) for a in np.linspace(0.2, 0.7, 11)]), axis=0)
    assert wc.J_worst <= np.min(worst) * (1 + 1e-9)


def test_minimax_regret_beats_a_dense_grid_search(scalar, wide):
    """The dense yardstick: 41 x 41 policies x 26 alphas, regret against the same J*;
    its winner, evaluated over continuous alpha like ours, is not better than ours."""
    low, high = 0.1, 0.9
    res = wide
    assert res.regret > 0.0
    alphas = np.linspace(low, high, 26)
    jstar = np.array([scalar.optimum(a)[1] for a in alphas])
    ax = np.linspace(0.0, 1.0, 41)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    reg = np.max(np.stack([_j(scalar, a, pp, qq) / js - 1 for a, js in zip(alphas, jstar)]),
                 axis=0)
    i = np.unravel_index(np.argmin(reg), reg.shape)
    grid_cont, _ = robust.max_regret(scalar, np.array([pp[i], qq[i]]), low, high)
    assert res.regret <= grid_cont + 1e-9
    # the reported regret is the max over alpha: no dense alpha shows more
    mine = np.array([float(scalar.values(a, [[res.p, res.q]])[0]) for a in alphas])
    assert res.regret >= np.max(mine / jstar - 1) - 1e-12
    jw = float(scalar.values(res.alpha_worst, [[res.p, res.q]])[0])
    assert res.regret == pytest.approx(jw / scalar.optimum(res.alpha_worst)[1] - 1, abs=1e-12)
    assert low <= res.alpha_worst <= high


def test_the_inner_max_is_the_max_over_a_dense_alpha_axis(scalar):
    """max_regret of fixed policies (an end or a root of dr/dalpha) against 161 alphas:
    never below the dense max, and above it only by what lies between two of its points."""
    low, high = 0.1, 0.9
    dense = np.linspace(low, high, 161)
    jstar = np.array([scalar.optimum(a)[1] for a in dense])
    for x in ([0.5, 0.5], [1.0, 0.3], [0.2, 1.0]):
        r, a = robust.max_regret(scalar, np.array(x), low, high)
        curve = np.array([float(scalar.values(b, [x])[0]) for b in dense]) / jstar - 1
        assert np.max(curve) - 1e-12 <= r <= np.max(curve) + 1e-4
        assert low <= a <= high


def test_minimax_regret_on_a_short_interval_beats_a_dense_search(scalar):
    """[0.3, 0.5] (regret 0.8 %, p* inside (0, 1)): against 26 x 26 policies x 11 alphas,
    regret against the same J*."""
    low, high = 0.3, 0.5
    res = robust.minimax_regret(scalar, low, high)
    assert 0.0 < res.p < 1.0
    alphas = np.linspace(low, high, 11)
    jstar = np.array([scalar.optimum(a)[1] for a in alphas])
    ax = np.linspace(0.0, 1.0, 26)
    pp, qq = np.meshgrid(ax, ax, indexing="ij")
    reg = np.max(np.stack([_j(scalar, a, pp, qq) / js - 1 for a, js in zip(alphas, jstar)]),
                 axis=0)
    # ours, its max over continuous alpha, against the grid winner's max over 11 alphas
    # only (a lower bound of its continuous max): ours is better all the same
    assert 0.0 < res.regret <= np.min(reg)
    mine = np.array([float(scalar.values(a, [[res.p, res.q]])[0]) for a in alphas])
    assert res.regret >= np.max(mine / jstar - 1) - 1e-12
    assert low <= res.alpha_worst <= high


def test_regret_is_zero_on_a_point_interval(scalar):
    for a in (0.3, 0.8):
        res = robust.minimax_regret(scalar, a, a)
        assert 0.0 <= res.regret <= 1e-8
        assert res.alpha_worst == a
        jj = float(scalar.values(a, [[res.p, res.q]])[0])
        assert jj <= scalar.optimum(a)[1] * (1 + 1e-8)


def test_regret_grows_with_the_interval(scalar, wide):
    small = robust.minimax_regret(scalar, 0.3, 0.5)
    assert 0 < small.regret < wide.regret


def test_a_coordinate_j_does_not_depend_on_is_free_and_set_by_the_tie_rule():
    """A camera far better than the GPS and without wait: always the camera (q = 0) for
    every alpha, J* constant, so the regret is 0 everywhere: p = 1 by the tie rule and
    alpha_worst the interval's low end, and both are reported free / tied."""
    from securetrack_cli.model.chain import free_coordinates
    from securetrack_cli.workflows.defences import policy_words

    sharp = EstimationProblem(np.array([[0.9]]), np.eye(1), np.eye(1), 4.0 * np.eye(1),
                              0.01 * np.eye(1))
    b = _bound(sharp)
    res = robust.minimax_regret(b, 0.25, 0.75)
    assert (res.p, res.q) == (1.0, 0.0)
    assert res.regret <= 1e-9 and res.alpha_worst == 0.25
    # J really does not depend on p there (the reason for the rule)
    jp = b.values(0.5, [[0.2, 0.0], [0.7, 0.0], [1.0, 0.0]])
    assert np.ptp(jp) <= 1e-12 * jp[0]
    assert [bool(v) for v in free_coordinates(res.p, res.q)] == [True, False]
    assert policy_words(res.p, res.q) == "p = 1 (free), q = 0.0000"


#: The previous method's answers on configs/quick.yaml (Nelder-Mead and SLSQP on single
#: points, J* by a grid plus Nelder-Mead): (D, low, high) -> (p, q, regret).
BEFORE = {(0, 0.2, 0.8): (0.9999999999999994, 0.623735412779573, 0.1944524020065439),
          (1, 0.3, 0.7): (0.36048597351563344, 0.9999999999999998, 0.24198118722107997)}


@pytest.mark.parametrize("case", sorted(BEFORE))
def test_the_regret_is_never_larger_than_the_previous_methods(case):
    """On the paper's physics (configs/quick.yaml): our regret is no larger than the one
    the previous method reported, nor than its policy's regret under our J*."""
    wait, low, high = case
    b = _bound(EstimationProblem.paper(), wait)
    res = robust.minimax_regret(b, low, high)
    p, q, before = BEFORE[case]
    assert res.regret <= before + 1e-12
    assert res.regret <= robust.max_regret(b, np.array([p, q]), low, high)[0] + 1e-12


def test_bad_interval(scalar):
    with pytest.raises(ValueError):
        robust.worst_case(scalar, 0.6, 0.5)
    with pytest.raises(ValueError):
        robust.minimax_regret(scalar, -0.1, 0.5)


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
        # the worst case has q = 0: p is free there (the file says so), the rest is not
        np.testing.assert_array_equal(f["optimize/robust/worst_case/p"].attrs["free"], [1, 1])
        for name in ("robust/p", "robust/q", "robust/worst_case/q"):
            np.testing.assert_array_equal(f[f"optimize/{name}"].attrs["free"], [0, 0])
    assert (data.low, data.high) == (0.1, 0.85)
    from securetrack_cli.cli.text import robust_block

    rows = robust_block(data)[2:]
    assert [r.split()[5:7] for r in rows] == [["1", "(free)"]] * 2
    assert all("(free)" not in " ".join(r.split()[:5]) for r in rows)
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
        # the tie rule: on p = 0 the regret does not depend on q (the largest q), on
        # q = 0 not on p (the largest p)
        want = best[1]
        if want[0] == 0:
            want = (want[0], s.q[-1])
        elif want[1] == 0:
            want = (s.p[-1], want[1])
        assert (got.p[i], got.q[i]) == want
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


def test_one_robust_policy_whichever_command_asks(isolated, capsys, monkeypatch):
    """`optimize --robust` and `simulate --policy robust` on the same interval and physics
    run one cached task: simulate reads optimize's entry (its own computation is never
    called), and with `--optimize OPT.h5` reads the file's policy and says so."""
    from clikit import run, write

    from securetrack_cli.store.files import read_optimize
    from securetrack_cli.workflows import defences

    cfg = write("r.yaml", "name: r\nwait: [1]\nalpha: [0.3, 0.5]\n"
                          "simulation: {duration: 3.0, runs: 2, wait: 1, alpha: 0.4}\n")
    rc, so, se = run(capsys, "optimize", cfg, "--robust", "0.3:0.5", "-o", "opt.h5", "-q",
                     "-j", "1", "--cache-dir", "cache")
    assert rc == 0, se
    rob = read_optimize("opt.h5").robust

    def never(*args):
        raise AssertionError("the robust policy was computed again")

    monkeypatch.setattr(defences, "regret_task", never)
    lines = {}
    for how, extra in (("cache", ["--cache-dir", "cache"]),
                       ("file", ["--optimize", "opt.h5", "--cache-dir", "empty"])):
        rc, so, se = run(capsys, "simulate", cfg, "--policy", "robust", "--robust", "0.3:0.5",
                         "-o", f"{how}.h5", "-q", "-j", "1", *extra)
        assert rc == 0, se
        lines[how] = [ln for ln in (so + se).splitlines() if ln.startswith("robust for")]
    want = (f"robust for alpha in [0.3, 0.5], D = 1: "
            f"{defences.policy_words(rob.p[0], rob.q[0])}, regret {rob.regret[0]:.2%} at "
            f"alpha {rob.alpha_worst[0]:.4f}")
    assert lines["cache"] == [want]
    assert lines["file"] == [want + " (read from opt.h5)"]
