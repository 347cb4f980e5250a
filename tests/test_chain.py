"""The sensor-selection chain of eq. (5)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from securetrack_cli.model.chain import (
    mode_matrices, n_modes, sample_modes, stationary_distribution, transition_matrix)

prob = st.floats(0.0, 1.0)


@given(prob, prob, prob, st.integers(0, 6))
@settings(max_examples=200, deadline=None)
def test_rows_sum_to_one_and_stationary(p, q, alpha, wait):
    P = transition_matrix(p, q, alpha, wait)
    assert P.shape == (wait + 3, wait + 3)
    assert np.all(P >= 0)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-14)
    pi = stationary_distribution(p, q, alpha, wait)
    if p + q == 0:
        assert np.all(np.isnan(pi))
        return
    np.testing.assert_allclose(pi.sum(), 1.0, atol=1e-12)
    np.testing.assert_allclose(pi @ P, pi, atol=1e-12)


def test_structure_of_eq5():
    p, q, a = 0.3, 0.6, 0.2
    P = transition_matrix(p, q, a, 2)  # states 1..5
    np.testing.assert_allclose(P[0], [(1 - p) * (1 - a), (1 - p) * a, p, 0, 0])
    np.testing.assert_array_equal(P[0], P[1])
    np.testing.assert_array_equal(P[2], [0, 0, 0, 1, 0])
    np.testing.assert_array_equal(P[3], [0, 0, 0, 0, 1])
    np.testing.assert_allclose(P[4], [q * (1 - a), q * a, 1 - q, 0, 0])
    P0 = transition_matrix(p, q, a, 0)
    np.testing.assert_allclose(P0[2], [q * (1 - a), q * a, 1 - q])


def test_stationary_against_eigenvector():
    for p, q, a, d in [(0.2, 0.7, 0.4, 0), (0.9, 0.1, 0.0, 3), (0.5, 0.5, 1.0, 1)]:
        P = transition_matrix(p, q, a, d)
        vals, vecs = np.linalg.eig(P.T)
        v = np.real(vecs[:, np.argmin(np.abs(vals - 1))])
        np.testing.assert_allclose(stationary_distribution(p, q, a, d), v / v.sum(), atol=1e-12)


def test_boundary_cases():
    np.testing.assert_allclose(stationary_distribution(0.0, 0.4, 0.3, 2), [0.7, 0.3, 0, 0, 0])
    np.testing.assert_allclose(stationary_distribution(0.4, 0.0, 0.3, 2), [0, 0, 1 / 3, 1 / 3, 1 / 3])
    # p = q = 1 is periodic but pi still solves pi P = pi
    pi = stationary_distribution(1.0, 1.0, 0.5, 0)
    np.testing.assert_allclose(pi @ transition_matrix(1, 1, 0.5, 0), pi)


def test_long_sampled_chain_matches_stationary():
    p, q, a, d = 0.3, 0.45, 0.35, 2
    rng = np.random.default_rng(0)
    attack = rng.random((400, 600)) < a
    switch = rng.random((400, 600))
    r = sample_modes(p, q, d, attack, switch)[:, 100:].ravel()  # drop the start-up transient
    freq = np.bincount(r, minlength=n_modes(d) + 1)[1:] / r.size
    np.testing.assert_allclose(freq, stationary_distribution(p, q, a, d), atol=5e-3)
    # empirical transition matrix equals eq. (5)
    P = transition_matrix(p, q, a, d)
    paths = sample_modes(p, q, d, attack, switch)
    counts = np.zeros_like(P)
    np.add.at(counts, (paths[:, :-1].ravel() - 1, paths[:, 1:].ravel() - 1), 1)
    emp = counts / counts.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(emp, P, atol=1e-2)


def test_common_random_numbers_attack_sequence():
    rng = np.random.default_rng(1)
    attack = rng.random((3, 50)) < 0.5
    switch = rng.random((3, 50))
    r = sample_modes(0.0, 1.0, 0, attack, switch)  # always GPS: state follows the attack
    np.testing.assert_array_equal(r, 1 + attack)


def test_mode_matrices_eq6():
    c = np.eye(3)[:2]
    cs, rs = mode_matrices(c, np.eye(2), 4 * np.eye(2), 2)
    assert cs.shape == (5, 2, 3)
    np.testing.assert_array_equal(cs[0], c)
    np.testing.assert_array_equal(cs[4], c)
    for i in (1, 2, 3):
        assert not cs[i].any()  # "nothing" is exactly C_i = 0
    np.testing.assert_array_equal(rs[4], 4 * np.eye(2))
    np.testing.assert_array_equal(rs[0], np.eye(2))


def test_unique_stationary_of_one_policy_equals_the_batched_test():
    """A single policy is decided by its pattern of links (kept per pattern); every
    pattern of a 3 x 3 switching matrix gives the batched test's answer."""
    import itertools

    from securetrack_cli.model.chain import unique_stationary

    pats = np.array(list(itertools.product([0.0, 0.5], repeat=9))).reshape(-1, 3, 3)
    batched = unique_stationary(pats)
    single = np.array([unique_stationary(p[None])[0] for p in pats])
    assert np.array_equal(single, batched)
    assert 0 < batched.sum() < len(pats)  # both answers occur
    assert not unique_stationary(np.array([[[1.0, 0.0], [0.0, 1.0]]]))[0]  # p = q = 0


def test_chain_modes_shared_by_a_system_and_its_blocks():
    """A system and its decoupled blocks have one tuple of modes (an identity test
    compares them), equal to the modes built afresh."""
    from securetrack_cli.api import load_scenario
    from securetrack_cli.bound.decouple import decouple
    from securetrack_cli.model.chain import Mode, chain_modes

    system = load_scenario("configs/realistic.yaml").system()
    modes = chain_modes(system, 2)
    assert all(chain_modes(b.system, 2) is modes for b in decouple(system))
    assert modes == tuple(Mode(k, ph, j) for k, d in enumerate((0, 2)) for ph in range(d + 1)
                          for j in (0, 1))
