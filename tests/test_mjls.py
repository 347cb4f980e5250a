"""The general-scenario bound: chain modes, folded eq. (22), general kernel.

Each test checks the production solver against something it does not share code with:
the paper's specialised kernel, the plain unfolded value iteration of
``reference.j_est_reference_general``, a closed form (critical arrival probability), or a
limit (inflation 1 = no attack, inflation -> inf = loss).
"""
from __future__ import annotations

import numpy as np
import pytest

from securetrack_cli.bound import solve as bound
from securetrack_cli.bound.decouple import decouple
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.model import chain
from securetrack_cli.bound import general as mjls
from securetrack_cli.bound.reference import j_est_reference_general
from securetrack_cli.model.system import Attack, Sensor, System

PAPER = EstimationProblem.paper()


def paper_system(attack: Attack = Attack()) -> System:
    s = System.paper(PAPER.a, PAPER.w, PAPER.c, PAPER.v_gps, PAPER.v_camera)
    return System(s.a, s.w, s.sensors, attack)


def j_point(system, p, q, alpha, wait):
    return float(bound.j_est_points(system, wait, alpha, np.array([p]), np.array([q]))[0])


def coupled_system(attack: Attack, always_on: bool = True, gps_jam: str = "loss") -> System:
    """A 3-state unstable coupled plant that does not decouple; GPS reads two states,
    the camera one, an always-on sensor the third."""
    a = np.array([[1.05, 0.1, 0.0], [0.0, 0.95, 0.2], [0.05, 0.0, 1.02]])
    w = np.diag([1.0, 0.5, 0.2])
    sensors = [Sensor("gps", [[1.0, 0, 0], [0, 1.0, 0]], np.diag([1.0, 2.0]), jam=gps_jam),
               Sensor("camera", [[1.0, 0, 0]], [[4.0]])]
    if always_on:
        sensors.append(Sensor("imu", [[0, 0, 1.0]], [[9.0]], always_on=True))
    return System(a, w, tuple(sensors), attack)


# --------------------------------------------------------------------------- chain


@pytest.mark.parametrize("wait", [0, 1, 4])
def test_general_chain_is_eq5_for_the_paper_system(wait):
    s = paper_system()
    rng = np.random.default_rng(wait)
    for p, q, alpha in rng.uniform(size=(20, 3)):
        P = chain.general_transition_matrix(s, chain.policy_matrix(p, q), alpha, wait)
        np.testing.assert_array_equal(P, chain.transition_matrix(p, q, alpha, wait))
        pi = chain.stationary_from_matrix(P)
        np.testing.assert_allclose(pi, chain.stationary_distribution(p, q, alpha, wait),
                                   atol=1e-14)


def test_bursty_chain_keeps_the_average_jam_rate_and_its_memory():
    s = paper_system(Attack("bursty", 0.7))
    alpha, wait = 0.3, 2
    modes = chain.chain_modes(s, wait)
    assert len(modes) == 2 * (wait + 2)  # (S1 + camera phases) x (clear, jammed)
    P = chain.general_transition_matrix(s, chain.policy_matrix(0.4, 0.6), alpha, wait)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-15)
    pi = chain.stationary_from_matrix(P)
    jammed = np.array([md.jam == 1 for md in modes])
    assert pi[jammed].sum() == pytest.approx(alpha, abs=1e-13)
    # P(jammed next | jammed) = alpha + c (1 - alpha) from every jammed mode
    for i in np.flatnonzero(jammed):
        assert P[i, jammed].sum() == pytest.approx(alpha + 0.7 * (1 - alpha), abs=1e-14)


def test_unique_stationary_detects_two_closed_classes():
    pol = chain.policy_matrix(np.array([0.0, 0.0, 0.5, 1.0]), np.array([0.0, 1.0, 0.0, 1.0]))
    assert chain.unique_stationary(pol).tolist() == [False, True, True, True]
    three = np.array([[1.0, 0, 0], [0, 0.5, 0.5], [0, 0.5, 0.5]])  # {S1} and {S2, S3}
    assert not chain.unique_stationary(three)
    assert chain.unique_stationary(np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]]))


# --------------------------------------------------------------------------- kernel


def test_general_kernel_equals_the_paper_kernel_on_the_paper_system():
    """Bursty with c = 0 is Bernoulli but takes the general path: same J (1e-10)."""
    general = paper_system(Attack("bursty", 0.0))
    assert general.paper_matrices() is None
    rng = np.random.default_rng(7)
    pts = [(0.3, 0.6, 0.2, 0), (0, 1, 0.5, 0), (1, 0, 0.5, 1), (1, 1, 0.4, 0),
           (0.05, 0.9, 0.55, 1), (0.0, 0.5, 1.0, 0), (0.5, 0.0, 0.9, 2)]
    pts += [(p, q, a, int(d)) for p, q, a, d in
            zip(*rng.uniform(size=(3, 12)), rng.integers(0, 4, 12))]
    for p, q, alpha, wait in pts:
        ref = j_point(PAPER, p, q, alpha, wait)
        got = j_point(general, p, q, alpha, wait)
        if np.isinf(ref):
            assert np.isinf(got)
        else:
            assert got == pytest.approx(ref, rel=1e-10), (p, q, alpha, wait)


def test_general_kernel_grid_matches_paper_kernel_including_inf_and_nan():
    grid = np.linspace(0.0, 1.0, 11)
    general = paper_system(Attack("bursty", 0.0))
    for wait, alpha in [(0, 0.4), (2, 1.0)]:
        ref = bound.j_est_slice(PAPER, wait, alpha, grid, grid)
        got = bound.j_est_slice(general, wait, alpha, grid, grid)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
        np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
        ok = np.isfinite(ref)
        np.testing.assert_allclose(got[ok], ref[ok], rtol=1e-10)


@pytest.mark.parametrize("attack", [Attack("bursty", 0.6), Attack("bernoulli"),
                                    Attack("bursty", 0.3, 5.0)])
@pytest.mark.parametrize("always_on", [True, False])
@pytest.mark.parametrize("gps_jam", ["loss", "noise"])
def test_production_matches_plain_unfolded_reference(attack, always_on, gps_jam):
    if gps_jam == "noise" and attack.inflation == 1.0:
        attack = Attack(attack.model, attack.correlation, 20.0)
    s = coupled_system(attack, always_on, gps_jam)
    rng = np.random.default_rng(11)
    for p, q, alpha, wait in [(0.3, 0.6, 0.2, 0), (0.2, 0.7, 0.4, 2), (0.9, 0.3, 0.6, 1)] + \
            [(p, q, a, int(d)) for p, q, a, d in zip(*rng.uniform(0.05, 0.95, (3, 3)),
                                                     rng.integers(0, 3, 3))]:
        ref = j_est_reference_general(s, chain.policy_matrix(p, q), alpha, wait, tol=1e-12)
        assert j_point(s, p, q, alpha, wait) == pytest.approx(ref, rel=1e-7)


def test_three_sensors_against_the_reference():
    base = coupled_system(Attack("bursty", 0.4))
    uwb = Sensor("uwb", [[0, 1.0, 0]], [[2.0]], wait=1, jam="loss")
    s = System(base.a, base.w, base.sensors[:2] + (uwb,) + base.sensors[2:], base.attack)
    rng = np.random.default_rng(3)
    for _ in range(4):
        pol = rng.dirichlet(np.ones(3), size=3)
        alpha, wait = rng.uniform(0.1, 0.8), int(rng.integers(0, 3))
        ref = j_est_reference_general(s, pol, alpha, wait, tol=1e-12)
        got = float(bound.j_est_matrices(s, pol[None], alpha=alpha, wait=wait)[0])
        assert got == pytest.approx(ref, rel=1e-7)


def test_splitting_the_camera_into_two_identical_cameras_changes_nothing():
    """Two identical cameras chosen half and half are one camera (the modes lump)."""
    two = paper_system(Attack("bursty", 0.5))
    cam = two.sensors[1]
    for p, q, alpha, wait in [(0.3, 0.6, 0.2, 0), (0.7, 0.2, 0.6, 2)]:
        twin = Sensor("camera2", cam.c, cam.noise, wait=wait)  # S3's wait is its own
        three = System(two.a, two.w, two.sensors + (twin,), two.attack)
        pol = np.array([[1 - p, p / 2, p / 2], [q, (1 - q) / 2, (1 - q) / 2],
                        [q, (1 - q) / 2, (1 - q) / 2]])
        j3 = float(bound.j_est_matrices(three, pol[None], alpha=alpha, wait=wait)[0])
        assert j3 == pytest.approx(j_point(two, p, q, alpha, wait), rel=1e-9)


# --------------------------------------------------------------------------- closed forms


def scalar_system(a: float, attack: Attack) -> System:
    return System([[a]], [[1.0]], (Sensor("gps", [[1.0]], [[1.0]], jam="loss"),
                                   Sensor("camera", [[1.0]], [[4.0]])), attack)


@pytest.mark.parametrize("a", [1.2, 1.5])
def test_scalar_critical_arrival_probability_bernoulli(a):
    """p = 0 (only S1): finite exactly when alpha < 1 / a^2 (Sinopoli et al. 2004)."""
    s = scalar_system(a, Attack("bursty", 0.0))  # general path, Bernoulli jam law
    crit = 1.0 / a**2
    assert np.isfinite(j_point(s, 0.0, 0.5, crit - 0.02, 0))
    assert np.isinf(j_point(s, 0.0, 0.5, crit + 0.02, 0))


@pytest.mark.parametrize("c", [0.3, 0.5])
def test_scalar_critical_rate_bursty(c):
    """Bursty, p = 0: finite exactly when (alpha + c (1 - alpha)) a^2 < 1."""
    a = 1.2
    s = scalar_system(a, Attack("bursty", c))
    crit = (1.0 / a**2 - c) / (1.0 - c)  # alpha where (alpha + c(1-alpha)) a^2 = 1
    assert 0.0 < crit < 1.0
    assert np.isfinite(j_point(s, 0.0, 0.5, crit - 0.02, 0))
    assert np.isinf(j_point(s, 0.0, 0.5, crit + 0.02, 0))


def test_scalar_two_mode_fixed_point():
    """Scalar, p = 0, Bernoulli: eq. (22) is two scalar equations in Pibar_1 (GPS clear)
    and Pibar_2 (jammed): Pibar_j = (1 - alpha) g_j(Pibar_1) + alpha g_j(Pibar_2), with
    g_1 the measurement update and g_2 = a^2 x + w; J = (1 - alpha) Pibar_1 + alpha Pibar_2.
    Solved by scipy's root finder, independent of the kernel."""
    from scipy.optimize import fsolve

    a, v, alpha = 1.1, 1.0, 0.3
    s = scalar_system(a, Attack("bursty", 0.0))

    def g1(x):
        return a * a * x + 1 - a * a * x * x / (x + v)

    def g2(x):
        return a * a * x + 1

    def f(z):
        x1, x2 = z
        return [(1 - alpha) * g1(x1) + alpha * g1(x2) - x1,
                (1 - alpha) * g2(x1) + alpha * g2(x2) - x2]

    x1, x2 = fsolve(f, [2.0, 4.0], xtol=1e-14)
    assert np.allclose(f([x1, x2]), 0.0, atol=1e-10)
    expected = (1 - alpha) * x1 + alpha * x2
    assert j_point(s, 0.0, 0.5, alpha, 0) == pytest.approx(expected, rel=1e-9)


# --------------------------------------------------------------------------- limits


def test_bursty_with_no_memory_equals_bernoulli():
    for always_on in (True, False):
        bern = coupled_system(Attack("bernoulli"), always_on)
        burst = coupled_system(Attack("bursty", 0.0), always_on)
        for p, q, alpha, wait in [(0.3, 0.6, 0.2, 0), (0.2, 0.7, 0.4, 2), (1.0, 1.0, 0.5, 1)]:
            assert j_point(burst, p, q, alpha, wait) == pytest.approx(
                j_point(bern, p, q, alpha, wait), rel=1e-12)


def test_noise_jamming_with_inflation_one_is_no_attack():
    noisy = coupled_system(Attack("bursty", 0.5, 1.0), gps_jam="noise")
    clean = coupled_system(Attack("bernoulli"), gps_jam="loss")
    for p, q, alpha, wait in [(0.3, 0.6, 0.7, 0), (0.2, 0.7, 0.4, 2)]:
        assert j_point(noisy, p, q, alpha, wait) == pytest.approx(
            j_point(clean, p, q, 0.0, wait), rel=1e-12)


def test_noise_jamming_approaches_loss_as_inflation_grows():
    p, q, alpha, wait = 0.3, 0.6, 0.4, 1
    loss = j_point(coupled_system(Attack("bursty", 0.5)), p, q, alpha, wait)
    values = [j_point(coupled_system(Attack("bursty", 0.5, f), gps_jam="noise"),
                      p, q, alpha, wait) for f in (10.0, 1e3, 1e5, 1e8)]
    assert all(x < y for x, y in zip(values, values[1:]))  # monotone in the inflation
    assert all(v < loss for v in values)
    assert values[-1] == pytest.approx(loss, rel=1e-6)


def test_burstiness_hurts_at_the_same_average_rate():
    """More memory at the same alpha keeps the GPS jammed longer: J grows with c."""
    values = [j_point(paper_system(Attack("bursty", c)), 0.2, 0.8, 0.3, 0)
              for c in (0.0, 0.5, 0.9)]
    assert values[0] < values[1] < values[2]


def _share_of_time(system, policy, alpha, wait):
    """Stationary share of time on each selectable sensor from the general chain's modes."""
    modes = chain.chain_modes(system, wait)
    pi = chain.stationary_from_matrix(
        chain.general_transition_matrix(system, policy, alpha, wait, modes),
        chain.unique_stationary(policy))
    owner = np.array([md.sensor for md in modes])
    return np.stack([pi[..., owner == k].sum(axis=-1) for k in range(policy.shape[-1])], -1)


def test_the_general_chains_share_of_time_is_the_closed_form_for_two_sensors():
    s = paper_system()
    p, q = np.array([0.3, 0.0, 1.0]), np.array([0.6, 1.0, 0.0])
    for wait in (0, 3):
        got = _share_of_time(s, chain.policy_matrix(p, q), 0.4, wait)
        gps = q / (q + (wait + 1) * p)
        np.testing.assert_allclose(got, np.stack([gps, 1 - gps], axis=-1), atol=1e-14)
    assert np.isnan(_share_of_time(s, chain.policy_matrix(0.0, 0.0), 0.4, 0)).all()


@pytest.mark.parametrize("attack", [Attack("bursty", 0.5), Attack("bernoulli")])
def test_two_gainless_unknowns_eliminated_against_the_reference(attack):
    """Two loss-jammed sensors without waits and no always-on sensor: both jammed modes
    measure nothing and are eliminated before the LU (mjls.gainless); the result must
    still be the plain unfolded value iteration's, also where modes are transient."""
    base = coupled_system(attack, always_on=False)
    uwb = Sensor("uwb", [[0, 1.0, 0]], [[2.0]], jam="loss")
    s = System(base.a, base.w, base.sensors + (uwb,), attack)
    for wait in (0, 2):
        assert int(mjls.gainless(mjls.fold(s, wait)).sum()) == 2
    rng = np.random.default_rng(5)
    policies = list(rng.dirichlet(np.ones(3), size=(3, 3)))
    edge = np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.5], [0.5, 0.0, 0.5]])  # uwb transient
    for k, pol in enumerate(policies + [edge]):
        alpha, wait = (0.3, 2 * (k % 2)) if k < 3 else (0.2, 1)
        ref = j_est_reference_general(s, pol, alpha, wait, tol=1e-12)
        got = float(bound.j_est_matrices(s, pol[None], alpha=alpha, wait=wait)[0])
        assert got == pytest.approx(ref, rel=1e-7)


def test_the_bursty_paper_system_eliminates_its_jammed_gps():
    s = paper_system(Attack("bursty", 0.5))
    blk = decouple(s)[0].system
    for wait in (0, 1, 3):
        f = mjls.fold(blk, wait)
        assert [f.modes[u] for u in np.flatnonzero(mjls.gainless(f))] == \
            [chain.Mode(0, 0, 1)]  # S1 (the GPS), jammed
