"""Regime boundaries from the exact derivatives (policy/exact.py, optimize --boundaries
exact) against the bisection's brackets of the paper's Fig. 2 and the conditions they
solve, evaluated independently with the compiled kernel."""
from __future__ import annotations

import numpy as np
import pytest

import securetrack_cli as st
from clikit import run
from securetrack_cli.bound.solve import j_est_points
from securetrack_cli.policy.exact import exact_boundaries
from securetrack_cli.policy.regimes import regime_of
from securetrack_cli.policy.search import optimize_slice
from securetrack_cli.workflows.optimize import evaluator_for, sensor_waits

#: The bisection's Fig. 2 boundaries (midpoints of brackets <= 6.1e-7 wide), per D.
BISECTION = {0: (0.3758627, 0.3855753, 0.4482785), 1: (0.5382559, 0.5631461, 0.5754874),
             2: (0.6212173, 0.6267916, 0.6312350)}
HALF_BRACKET = 3.1e-7


@pytest.fixture(scope="module")
def paper():
    scenario = st.load_scenario(None)
    return scenario, evaluator_for(scenario)


def _boundaries(paper, wait, lo, hi):
    scenario, ev = paper
    waits = sensor_waits(scenario, wait)
    o_lo, o_hi = optimize_slice(ev.at(wait, lo), 2), optimize_slice(ev.at(wait, hi), 2)
    return exact_boundaries(ev, waits, wait, lo, hi, o_lo.x, o_hi.x, regime_of(o_lo, waits),
                            regime_of(o_hi, waits), o_lo.J, o_hi.J)


def _j(system, wait, alpha, p, q):
    return float(j_est_points(system, wait, alpha, np.array([p]), np.array([q]), 1e-13)[0])


def test_all_gps_to_mixed_is_where_the_multiplier_of_p_vanishes(paper):
    (row,) = _boundaries(paper, 0, 0.37, 0.38)
    assert row.method == "derivative" and (row.regime_lo, row.regime_hi) == (1, 3)
    assert abs(row.alpha - BISECTION[0][0]) <= HALF_BRACKET
    system = paper[0].system()
    # the one-sided dJ/dp at p = 0 (q = 1) changes sign there: differences of the kernel
    h = 1e-5
    for side in (-1, 1):
        a = row.alpha + side * 1e-4
        slope = (_j(system, 0, a, h, 1.0) - _j(system, 0, a, 0.0, 1.0)) / h
        assert np.sign(slope) == -side


def test_periodic_to_all_camera_is_where_the_two_minima_cross(paper):
    (row,) = _boundaries(paper, 0, 0.44, 0.45)
    assert row.method == "crossing" and (row.regime_lo, row.regime_hi) == (7, 2)
    assert abs(row.alpha - BISECTION[0][2]) <= HALF_BRACKET
    system = paper[0].system()
    j_periodic, j_camera = _j(system, 0, row.alpha, 1.0, 1.0), _j(system, 0, row.alpha, 1.0, 0.0)
    assert j_periodic == pytest.approx(j_camera, rel=1e-12)


@pytest.mark.slow
def test_every_fig2_boundary_is_in_the_bisection_bracket(paper):
    """All nine; the D = 2 mixed -> periodic root lies 9e-9 above its bracket, inside the
    band where J changes by less than the bisection's noise (1e-14 relative): there
    dJ/dp(1-, 1) > 0, so p = 1 is not yet optimal (J(1 - 1.3e-6, 1) < J(1, 1))."""
    steps = {0: [(0.37, 0.38), (0.38, 0.39), (0.44, 0.45)],
             1: [(0.53, 0.54), (0.56, 0.57), (0.57, 0.58)],
             2: [(0.62, 0.63), (0.63, 0.64)]}
    for wait, brackets in steps.items():
        rows = [r for lo, hi in brackets for r in _boundaries(paper, wait, lo, hi)]
        assert [r.method for r in rows] != [] and all(r.method != "bisection" for r in rows)
        for row, want in zip(rows, BISECTION[wait]):
            assert abs(row.alpha - want) <= HALF_BRACKET + 1e-8, (wait, row)


def test_optimize_exact_writes_gradient_and_method(tmp_path, capsys):
    scenario = {"name": "t", "wait": [0], "alpha": [0.44, 0.45]}
    data = st.run_optimize(scenario, boundaries="exact")
    assert list(data.boundaries["method"]) == ["crossing"]
    assert data.gradient.shape == (1, 2, 3)
    path = st.save(data, tmp_path / "t.h5")
    back = st.read_optimize(path)
    assert list(back.boundaries["method"]) == ["crossing"]
    for k, a in enumerate(back.alpha):
        p, q = back.x[0, k]
        g = st.gradient(p, q, alpha=float(a), wait=0)
        np.testing.assert_allclose(back.gradient[0, k], [g.dp, g.dq, g.dalpha], rtol=1e-9)
    rc, out, err = run(capsys, "show", path)
    assert rc == 0 and "(crossing; regimes certified at" in out and "dJ/dalpha" in out
    rc, out, err = run(capsys, "optimize", "--boundaries", "newton", "-o", tmp_path / "x.h5")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--boundaries" in err
    assert not (tmp_path / "x.h5").exists()


def test_a_change_not_found_exactly_is_bisected(paper, monkeypatch):
    import securetrack_cli.policy.exact as exact

    monkeypatch.setattr(exact, "MAX_GRADIENTS", 0)  # no derivative evaluation allowed
    (row,) = _boundaries(paper, 0, 0.44, 0.45)
    assert row.method == "bisection" and (row.regime_lo, row.regime_hi) == (7, 2)
    assert row.alpha_hi - row.alpha_lo <= 1e-6
    assert row.alpha_lo - 1e-9 <= BISECTION[0][2] <= row.alpha_hi + 1e-7
