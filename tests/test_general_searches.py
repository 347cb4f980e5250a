"""The general kernel's searches: a search's derivative calls at one (D, alpha) warm-start
from its last solutions (bound/general.py: history), and the exact boundaries bisect from
the ends' optima alone, confirmed by the full search (policy/exact.py)."""
from __future__ import annotations

import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.bound.gradient import gradient_points
from securetrack_cli.bound.solve import gradient_general_points
from securetrack_cli.policy.exact import exact_boundaries, located
from securetrack_cli.policy.regimes import regime_of
from securetrack_cli.workflows.optimize import evaluator_for, sensor_waits

#: The paper's physics jammed in bursts: the general kernel; at D = 0 its optimum changes
#: regime once in [0, 0.1] (all-GPS -> mixed) and twice in [0.4, 0.5] (periodic -> mixed
#: -> all-camera).
BURSTY = {"name": "bursty", "attack": {"model": "bursty", "correlation": 0.5}, "wait": [0],
          "alpha": [0.0, 0.1, 0.4, 0.5]}


@pytest.fixture(scope="module")
def bursty():
    scenario = st.load_scenario(BURSTY)
    return scenario, evaluator_for(scenario)


def test_warm_started_derivatives_equal_the_numpy_adjoint(bursty):
    """Calls that share one work dict (a descent's path at one alpha) warm-start from the
    last solution, and give the numbers of the adjoint on the unfolded chain in numpy
    (an independent derivation), cold."""
    system = bursty[0].system()
    work: dict = {}
    path = [(0.30, 0.70), (0.31, 0.69), (0.33, 0.66), (0.5, 0.5), (0.0, 0.8), (0.2, 1.0)]
    for p, q in path:
        j, g = gradient_general_points(system, 1, 0.35, [p], [q], work=work)
        plain = gradient_points(system, p, q, alpha=0.35, wait=1, compiled=False)
        assert j[0] == pytest.approx(plain.J, rel=1e-11)
        np.testing.assert_allclose(g[0], plain[1:], rtol=1e-7, atol=1e-9 * plain.J)
    histories = [w["history"] for w in work.values()]
    assert histories and all(h[2][0] > 0 for h in histories)  # a solution kept for the next


def _rows(bursty, lo, hi, local=None, samples=None):
    scenario, ev = bursty
    waits = sensor_waits(scenario, 0)
    o_lo, o_hi = ev.optimum(0, lo), ev.optimum(0, hi)
    args = (ev, waits, 0, lo, hi, o_lo.x, o_hi.x, regime_of(o_lo, waits),
            regime_of(o_hi, waits), o_lo.J, o_hi.J, samples)
    return exact_boundaries(*args) if local is None else located(*args, local=local)


@pytest.mark.parametrize("lo, hi", [(0.0, 0.1), (0.4, 0.5)])
def test_the_local_bisection_finds_the_full_searchs_boundaries(bursty, lo, hi):
    """exact_boundaries on the general kernel (midpoints from the ends' optima) against
    the bisection whose every midpoint is the full search: the same changes, regimes,
    methods and roots (Brent to 1e-12 from brackets 1e-3 wide)."""
    fast, full = _rows(bursty, lo, hi), _rows(bursty, lo, hi, local=False)
    assert len(fast) == len(full) >= 1
    for a, b in zip(fast, full):
        assert (a.regime_lo, a.regime_hi, a.method) == (b.regime_lo, b.regime_hi, b.method)
        assert a.method != "bisection" and abs(a.root - b.root) <= 1e-10


def test_an_unconfirmed_local_bisection_is_searched_again_in_full(bursty, monkeypatch):
    """No root certified: the local bisection's changes are not confirmed, its optima are
    dropped from the samples, and the change is bisected with the full search."""
    import securetrack_cli.policy.exact as exact

    monkeypatch.setattr(exact, "MAX_GRADIENTS", 0)  # no derivative evaluation allowed
    samples: list = []
    (row,) = _rows(bursty, 0.0, 0.1, samples=samples)
    full: list = []
    (want,) = _rows(bursty, 0.0, 0.1, local=False, samples=full)
    assert row.method == "bisection" and (row.regime_lo, row.regime_hi) == (1, 3)
    assert (row.alpha_lo, row.alpha_hi) == (want.alpha_lo, want.alpha_hi)
    assert [s[0] for s in samples] == [s[0] for s in full]
