"""The general kernel against a reference that shares no code with it (tests/plain_general.py:
its own modes, transitions, measurements, stationary distribution and value iteration).

Three selectable sensors with distinct waits (0, D = 2, 1), distinct rows and noises, each
jammed its own way (loss, none, noise), and switching matrices with every entry inside
(0, 1): a transition or a wait taken from the wrong sensor changes J far beyond the
tolerance, which the mutation tests below show on the reference itself.
"""
from __future__ import annotations

import numpy as np
import pytest

import plain_general as plain
from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import Attack, Sensor, System

A = np.array([[1.02, 0.1], [0.0, 0.98]])
W = np.diag([0.05, 0.2])
C1, R1 = np.array([[1.0, 0.0]]), np.array([[1.0]])                        # gps: position
C2, R2 = np.eye(2), np.array([[6.0, 1.0], [1.0, 3.0]])                    # camera: both
C3, R3 = np.array([[1.0, 0.5]]), np.array([[2.5]])                        # uwb: a mix
D = 2                      # S2's wait (the axis); S1 waits 0, S3 waits 1
WAITS = [0, D, 1]
JAMS = ["loss", "none", "noise"]
INFLATION = 4.0
#: the production kernel converges to solver tol 1e-9 (relative), the reference to 1e-12
REL = 1e-8


def system(correlation: float = 0.0) -> System:
    attack = (Attack("bursty", correlation=correlation, inflation=INFLATION) if correlation
              else Attack("bernoulli", inflation=INFLATION))
    return System(A, W, (Sensor("gps", C1, R1, jam="loss"), Sensor("camera", C2, R2),
                         Sensor("uwb", C3, R3, jam="noise", wait=1)), attack)


def policies(seed: int, n: int = 3) -> np.ndarray:
    """Switching matrices with every entry in [0.1, 0.8] (no corner, no zero)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.dirichlet(np.ones(3), size=3)
        if p.min() >= 0.1 and p.max() <= 0.8:
            out.append(p)
    return np.array(out)


def reference(policy, alpha, correlation=0.0, waits=WAITS, sensors=None):
    sensors = sensors or [(C1, R1, "loss"), (C2, R2, "none"), (C3, R3, "noise")]
    return plain.j_bound(A, W, sensors, waits, policy, alpha, c=correlation,
                         inflation=INFLATION)


@pytest.mark.parametrize("alpha,correlation", [(0.0, 0.0), (0.3, 0.0), (0.7, 0.0),
                                               (0.4, 0.6)])
def test_three_sensors_distinct_waits_and_rows_match_the_plain_reference(alpha, correlation):
    pols = policies(seed=int(100 * alpha + 10 * correlation))
    got = bound.j_est_matrices(system(correlation), pols, alpha=alpha, wait=D)
    want = [reference(p, alpha, correlation) for p in pols]
    assert np.all(np.isfinite(want))
    np.testing.assert_allclose(got, want, rtol=REL)


def test_the_chain_of_the_reference_is_a_chain():
    """Its own sanity: rows of the transition matrix sum to 1, pi is a distribution, and
    the share of time at S_k's phases is (its visits) x (d_k + 1)."""
    pol = policies(seed=3, n=1)[0]
    ms, T = plain.chain(pol, WAITS, 0.3)
    np.testing.assert_allclose(T.sum(axis=1), 1.0, atol=1e-14)
    pi = plain.stationary(T)
    assert pi.min() >= 0 and pi.sum() == pytest.approx(1.0)
    # visits: the stationary law nu of the switching matrix; time share nu_k (d_k+1) / sum
    vals, vecs = np.linalg.eig(pol.T)
    nu = np.real(vecs[:, np.argmin(np.abs(vals - 1))])
    nu /= nu.sum()
    share = nu * (np.array(WAITS) + 1)
    share /= share.sum()
    got = [sum(pi[i] for i, md in enumerate(ms) if md[0] == k) for k in range(3)]
    np.testing.assert_allclose(got, share, rtol=1e-10)
    jammed = sum(pi[i] for i, md in enumerate(ms) if md[2] == 1)
    assert jammed == pytest.approx(0.3, rel=1e-10)


@pytest.mark.parametrize("mutation", ["S3 waits like S2", "S3 switches like S2",
                                      "S3 measures like S2"])
def test_a_scenario_with_s3_mixed_up_with_s2_is_far_from_the_bound(mutation):
    """What the comparison above would see if the production chain gave S3 something of
    S2's: J of the mutated scenario (by the reference) differs from the production bound
    of the true one by far more than the tolerance."""
    alpha = 0.3
    pols = policies(seed=30)
    got = bound.j_est_matrices(system(), pols, alpha=alpha, wait=D)
    for pol, j in zip(pols, got):
        waits, sensors, p = list(WAITS), None, pol.copy()
        if mutation == "S3 waits like S2":
            waits[2] = waits[1]
        elif mutation == "S3 switches like S2":
            p[2] = p[1]
        else:
            sensors = [(C1, R1, "loss"), (C2, R2, "none"), (C2, R2, "noise")]
        wrong = reference(p, alpha, waits=waits, sensors=sensors)
        assert abs(wrong / j - 1) > 1000 * REL, (mutation, wrong, j)
