"""The steady window (simulation.settle): the steady mean of tr(Pi_k) is the plain mean over
every run and every step with t >= settle, a window whose mean still moves is "not
settled", and the key is checked like any other."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from securetrack_cli.errors import UserError
from securetrack_cli.scenario.load import parse_config, recorded_settle
from securetrack_cli.simulation.montecarlo import policy_summaries
from securetrack_cli.simulation.steady import steady_trace

TIME = np.arange(0, 601) * 0.1            # 60 s at Ts = 0.1
RUNS = 40


def _traces(tau: float, seed: int = 0) -> np.ndarray:
    """0.09 + 2 exp(-t / tau) + independent noise of 0.002 per run and step."""
    rng = np.random.default_rng(seed)
    return 0.09 + 2.0 * np.exp(-TIME / tau)[None, :] + 0.002 * rng.standard_normal((RUNS, TIME.size))


def test_the_steady_mean_is_the_plain_mean_after_settle():
    tr = _traces(1.0)
    found = steady_trace(TIME, tr, 10.0)
    on = TIME >= 10.0 - 1e-9
    assert found["mean"] == pytest.approx(np.mean(tr[:, on]), rel=1e-12)
    assert found["se"] == pytest.approx(np.std(tr[:, on].mean(axis=1), ddof=1) / np.sqrt(RUNS))
    assert found["window"] == (10.0, 60.0)


def test_a_transient_that_has_decayed_is_settled_and_one_that_has_not_is_not():
    # exp(-10 / 1) * 2 = 9e-5 at 10 s: far below the noise, settled
    assert steady_trace(TIME, _traces(1.0), 10.0)["settled"] is True
    # tau = 15 s: still 0.1 at 30 s (the slowly converging filter)
    slow = steady_trace(TIME, _traces(15.0), 10.0)
    assert slow["settled"] is False and slow["drift"] < 0
    # a later window of the same runs still moves (2 exp(-55 / 15) = 0.05); a faster one not
    assert steady_trace(TIME, _traces(15.0), 55.0)["settled"] is False
    assert steady_trace(TIME, _traces(3.0), 40.0)["settled"] is True


def test_a_deterministic_periodic_trace_is_settled():
    # tr(Pi_k) of a camera every third step: the same for every run, period 3 steps; the
    # halves' means differ by a part in 1e5 of the mean (no spread: no standard error)
    period = 0.07 + 0.01 * (np.arange(TIME.size) % 3)
    tr = np.broadcast_to(period, (RUNS, TIME.size))
    assert steady_trace(TIME, tr, 10.0)["settled"] is True


def test_one_run_or_an_empty_window_cannot_be_told():
    assert steady_trace(TIME, _traces(1.0)[:1], 10.0)["settled"] is None
    empty = steady_trace(TIME, _traces(1.0), 100.0)
    assert empty["settled"] is None and np.isnan(empty["mean"])


def _run(trace_cov, j_bound):
    runs = trace_cov.shape[0]
    return SimpleNamespace(p=0.0, q=1.0, J_bound=j_bound, error=np.ones((runs, TIME.size)),
                           cost=np.arange(runs, dtype=float), trace_cov=trace_cov)


def test_the_summary_uses_the_window_and_has_no_ratio_without_a_bound():
    tr = _traces(15.0)
    rows = policy_summaries(TIME, {"a": _run(tr, 0.091), "b": _run(tr, np.inf)}, 20.0)
    on = TIME >= 20.0 - 1e-9
    assert rows[0]["trace_cov_ss"] == pytest.approx(np.mean(tr[:, on]), rel=1e-12)
    assert rows[0]["settled"] is False and rows[0]["steady_window"] == (20.0, 60.0)
    assert rows[0]["ratio_to_bound"] == pytest.approx(rows[0]["trace_cov_ss"] / 0.091)
    assert np.isnan(rows[1]["ratio_to_bound"])


def test_the_key_is_checked_and_recorded_only_where_it_is_set():
    base = {"name": "s", "simulation": {"duration": 30.0}}
    with pytest.raises(UserError, match=r"simulation\.settle: must be below "
                                        r"simulation\.duration \(30 s\), got 30"):
        parse_config({**base, "simulation": {"duration": 30.0, "settle": 30.0}})
    with pytest.raises(UserError, match=r"simulation\.settle: must be >= 0"):
        parse_config({**base, "simulation": {"settle": -1}})
    plain = parse_config(base)
    assert "settle" not in plain.to_dict()["simulation"]
    assert recorded_settle(plain.to_yaml()) == 10.0
    late = parse_config({**base, "simulation": {"duration": 30.0, "settle": 20.0}})
    assert late.simulation.settle == 20.0 and recorded_settle(late.to_yaml()) == 20.0
