"""The compiled kernel's shortcuts against one-point-per-call solves and the reference.

Within one call the kernel (securetrack_cli.kernel) warm-starts each point from the
solutions of the previous points, extrapolated along the grid line when the steps are
equal, eliminates Y_2, and copies J(0, q) and J(p, 0). A call with a single point uses
none of the warm-start machinery (it is a cold start), so comparing a whole line or grid
in one call with the same points one per call checks every shortcut; the reference
(plain value iteration over all modes) checks the elimination.
"""
import numpy as np
import pytest

from securetrack_cli.bound.solve import j_est_slice, j_est_points
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.model.quadrotor import linear_model
from securetrack_cli.bound.reference import j_est_reference

PAPER = EstimationProblem.paper()
A, _ = linear_model()


def one_per_call(prob, wait, alpha, ps, qs):
    return np.array([j_est_points(prob, wait, alpha, np.array([p]), np.array([q]))[0]
                     for p, q in zip(ps, qs)])


def assert_same(got, want, rtol=1e-9):
    assert np.array_equal(np.isinf(got), np.isinf(want))
    assert np.array_equal(np.isnan(got), np.isnan(want))
    fin = np.isfinite(want)
    np.testing.assert_allclose(got[fin], want[fin], rtol=rtol)


@pytest.mark.parametrize("wait,alpha", [(0, 0.45), (1, 0.3), (2, 0.63), (0, 0.99), (2, 1.0)])
def test_grid_lines_in_one_call_equal_one_point_per_call(wait, alpha):
    """Rows and columns of a grid (equal steps: quadratic extrapolation), through the
    transition region and, at alpha near 1, through the divergent (+inf) cells."""
    g = np.round(np.arange(0, 1.0001, 0.05), 10)
    for p in (0.0, 0.05, 0.5, 1.0):
        qs = g
        ps = np.full_like(qs, p)
        assert_same(j_est_points(PAPER, wait, alpha, ps, qs), one_per_call(PAPER, wait, alpha, ps, qs))
    qs = np.full_like(g, 0.3)
    assert_same(j_est_points(PAPER, wait, alpha, g, qs), one_per_call(PAPER, wait, alpha, g, qs))


def test_uneven_and_shuffled_points_equal_one_point_per_call():
    """No equal steps (plain warm start only), points in random order, jumps back and forth."""
    rng = np.random.default_rng(5)
    ps = np.round(rng.random(25), 3)
    qs = np.round(rng.random(25), 3)
    ps[:3], qs[:3] = [0.2, 0.2, 0.2], [0.1, 0.3, 0.35]  # collinear, unequal steps
    for wait, alpha in ((0, 0.5), (2, 0.8)):
        assert_same(j_est_points(PAPER, wait, alpha, ps, qs), one_per_call(PAPER, wait, alpha, ps, qs))


def test_copied_edges_equal_one_point_per_call():
    """J(0, q) and J(p, 0) are solved once per call and copied: the copies equal solves."""
    g = np.linspace(0, 1, 6)
    for wait, alpha in ((0, 0.4), (2, 0.97), (1, 1.0)):
        grid = j_est_slice(PAPER, wait, alpha, g, g)
        pp, qq = np.meshgrid(g, g, indexing="ij")
        edge = (pp == 0) | (qq == 0)
        want = one_per_call(PAPER, wait, alpha, pp[edge], qq[edge])
        assert_same(grid[edge], want)


def test_far_warm_starts_on_small_noise_lines():
    """Physically sized noises: Newton starts far from the fixed point; a line in one call
    (extrapolated starts) still equals the cold solves."""
    w = np.diag([1e-2, 1e-2, 1e-2, 1e-6, 1e-6, 1e-6] * 2)
    prob = EstimationProblem(A, w, np.eye(12), 1e-2 * np.eye(12), 4e-2 * np.eye(12))
    qs = np.round(np.arange(0.05, 1.0001, 0.05), 10)
    for wait, alpha in ((0, 0.3), (1, 0.9)):
        ps = np.full_like(qs, 0.25)
        assert_same(j_est_points(prob, wait, alpha, ps, qs), one_per_call(prob, wait, alpha, ps, qs))


@pytest.mark.parametrize("seed", [0, 1])
def test_y2_elimination_near_the_mode2_stability_limit(seed):
    """Y_2 is eliminated through (I - alpha (1-p) A (x) A)^-1. With rho(A) = 1.15 that
    inverse stops existing as a positive map at alpha (1-p) = 1/1.15^2 = 0.756: points on
    both sides, against the plain reference (which solves all modes together)."""
    rng = np.random.default_rng(seed)
    n, b = 3, 2
    a = rng.normal(size=(n, n))
    a *= 1.15 / max(abs(np.linalg.eigvals(a)))
    w = rng.normal(size=(n, n)); w = w @ w.T + 0.5 * np.eye(n)
    c = rng.normal(size=(b, n))
    v1 = rng.normal(size=(b, b)); v1 = v1 @ v1.T + np.eye(b)
    prob = EstimationProblem(a, w, c, v1, 3 * v1)
    for p, q, alpha, wait in [(0.2, 0.5, 0.9, 0), (0.05, 0.5, 0.7, 1), (0.1, 0.8, 0.85, 0),
                              (0.02, 0.9, 0.8, 2), (0.3, 0.3, 0.5, 1)]:
        ref = j_est_reference(prob, p, q, alpha, wait, tol=1e-12)
        got = j_est_points(prob, wait, alpha, np.array([p]), np.array([q]))[0]
        if np.isinf(ref):
            assert np.isinf(got)
        else:
            assert got == pytest.approx(ref, rel=1e-7)


# --------------------------------------------------------------------------- first run


def test_is_compiled_reads_numbas_cache_index(tmp_path):
    """True here (the session compiled the kernel, tests/conftest.py); False in a process
    whose numba cache directory is empty, i.e. after a fresh install (checked without
    compiling: is_compiled only reads the index)."""
    import subprocess
    import sys

    from securetrack_cli.bound.kernels import compile as jit
    from clikit import env

    assert jit.is_compiled(jit.PAPER)
    e = env()
    e["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    out = subprocess.run([sys.executable, "-c", "from securetrack_cli.bound.kernels import compile as jit; "
                          "print(jit.is_compiled(jit.PAPER))"], env=e, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False"]


def test_compile_notice_only_when_the_cache_is_missing(monkeypatch, capsys, tmp_path):
    """The CLI says once, on stderr, that it compiles, when (and only when) it must."""
    from securetrack_cli.bound.kernels import compile as jit
    from clikit import TINY, run, write

    cfg = write(tmp_path / "tiny.yaml", TINY)
    for missing in (True, False):
        monkeypatch.setattr(jit, "is_compiled", lambda kernel: not missing)
        rc, out, err = run(capsys, "sweep", cfg, "-q", "--no-cache", "-o", tmp_path / "t.h5")
        assert rc == 0
        lines = [line for line in err.splitlines() if "compiling" in line]
        assert len(lines) == (1 if missing else 0), err
        if missing:
            assert f"about {jit.PAPER.seconds} s" in lines[0]


def test_compile_notice_when_the_size_estimate_compiles_first(monkeypatch, capsys, tmp_path):
    """A sweep large enough to be timed first (the paper's Fig. 2: `securetrack sweep`
    right after an install) compiles the kernel in its size estimate: the notice comes
    there, once, and not again when the sweep finds the kernel compiled."""
    from securetrack_cli.bound.kernels import compile as jit
    from securetrack_cli.workflows import sweep as sw
    from clikit import TINY, run, write

    cfg = write(tmp_path / "tiny.yaml", TINY)
    compiled = set()
    ensure = jit.ensure_compiled

    def ensure_and_mark(kernel, notice=None):
        ensure(kernel, notice)
        compiled.add(kernel)

    monkeypatch.setattr(jit, "is_compiled", lambda kernel: kernel in compiled)
    monkeypatch.setattr(jit, "ensure_compiled", ensure_and_mark)
    monkeypatch.setattr(sw, "needs_estimate", lambda scenario, points: True)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "--no-cache", "-o", tmp_path / "t.h5")
    assert rc == 0, err
    assert [line for line in err.splitlines() if "compiling" in line] == [
        jit.notice_text(jit.PAPER)], err


def test_the_sweep_estimate_times_the_kernel_not_its_loading():
    """In a fresh process (kernel not yet loaded) the sweep's size estimate of the paper's
    Fig. 2 measures a point in milliseconds, not the second or more numba takes to load the
    cached kernel: were the loading timed, `securetrack sweep` would refuse Fig. 2 as
    'about 8.6 days' of work."""
    import subprocess
    import sys

    code = ("from securetrack_cli.scenario.load import default_scenario\n"
            "from securetrack_cli.workflows.sweep import estimate_sweep\n"
            "print(estimate_sweep(default_scenario(), 3090903, 2).seconds_per_point)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert float(res.stdout.strip().splitlines()[-1]) < 0.01
