"""Quadrotor model: linearisation against a numerical Jacobian, ZOH, structure checks."""
import numpy as np
import pytest
import scipy.linalg

from securetrack_cli.model.linalg import uncontrollable_states, unobservable_states, zoh
from securetrack_cli.model.quadrotor import (
    N_STATES, STATE_NAMES, QuadrotorParams, continuous_dynamics, continuous_linearisation,
    hover_input, linear_model, output_matrix, rotation_matrix)


def numerical_jacobian(params, eps=1e-6):
    x0 = np.zeros(N_STATES)
    u0 = hover_input(params)
    ac = np.zeros((N_STATES, N_STATES))
    bc = np.zeros((N_STATES, 4))
    for i in range(N_STATES):
        dx = np.zeros(N_STATES); dx[i] = eps
        ac[:, i] = (continuous_dynamics(x0 + dx, u0, params)
                    - continuous_dynamics(x0 - dx, u0, params)) / (2 * eps)
    for i in range(4):
        du = np.zeros(4); du[i] = eps
        bc[:, i] = (continuous_dynamics(x0, u0 + du, params)
                    - continuous_dynamics(x0, u0 - du, params)) / (2 * eps)
    return ac, bc


@pytest.mark.parametrize("params", [QuadrotorParams(),
                                    QuadrotorParams(mass=1.3, drag=(0.2, 0.5, 0.9),
                                                    inertia=(0.01, 0.02, 0.03))])
def test_linearisation_matches_numerical_jacobian(params):
    ac, bc = continuous_linearisation(params)
    an, bn = numerical_jacobian(params)
    np.testing.assert_allclose(ac, an, atol=1e-6)
    np.testing.assert_allclose(bc, bn, atol=1e-6)


def test_hover_is_equilibrium():
    p = QuadrotorParams()
    np.testing.assert_allclose(continuous_dynamics(np.zeros(12), hover_input(p), p), 0, atol=1e-12)


def test_rotation_matrix_zyx_and_orthogonal():
    r = rotation_matrix(0.3, -0.2, 1.1)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
    # a pure pitch tilts the thrust axis towards +x, a pure roll towards -y
    assert rotation_matrix(0, 0.1, 0)[0, 2] > 0
    assert rotation_matrix(0.1, 0, 0)[1, 2] < 0


def test_zoh_against_fine_euler_integration():
    ac, bc = continuous_linearisation(QuadrotorParams())
    a, b = zoh(ac, bc, 0.1)
    np.testing.assert_allclose(a, scipy.linalg.expm(ac * 0.1), rtol=1e-12)
    # integrate x' = Ac x + Bc u with u held, from x = 0, by tiny RK steps
    u = np.array([0.3, 1e-3, -2e-3, 5e-4])
    x = np.zeros(12)
    h = 1e-4
    for _ in range(1000):
        k1 = ac @ x + bc @ u
        k2 = ac @ (x + h / 2 * k1) + bc @ u
        k3 = ac @ (x + h / 2 * k2) + bc @ u
        k4 = ac @ (x + h * k3) + bc @ u
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(b @ u, x, rtol=1e-8, atol=1e-12)


def test_controllable_and_observable_with_full_state():
    a, b = linear_model()
    assert uncontrollable_states(a, b, STATE_NAMES) == []
    assert unobservable_states(a, np.eye(12), STATE_NAMES) == []


def test_unobservable_states_named():
    a, _ = linear_model()
    # positions only: yaw is decoupled from position at hover
    assert unobservable_states(a, output_matrix(["x", "y", "z"]), STATE_NAMES) == ["yaw", "yaw_rate"]
    # velocities only: positions cannot be recovered
    bad = unobservable_states(a, output_matrix(["vx", "vy", "vz", "yaw"]), STATE_NAMES)
    assert {"x", "y", "z"} <= set(bad)
    assert unobservable_states(a, output_matrix(["x", "y", "z", "yaw"]), STATE_NAMES) == []


def test_uncontrollable_detected():
    a, b = linear_model()
    b2 = b.copy(); b2[:, 3] = 0.0  # no yaw torque
    assert set(uncontrollable_states(a, b2, STATE_NAMES)) == {"yaw", "yaw_rate"}


def test_output_matrix_selects_by_name():
    c = output_matrix(["z", "x"])
    assert c.shape == (2, 12)
    assert c[0, STATE_NAMES.index("z")] == 1 and c[1, STATE_NAMES.index("x")] == 1
    np.testing.assert_array_equal(output_matrix("all"), np.eye(12))
    with pytest.raises(ValueError, match="unknown state"):
        output_matrix(["altitude"])


def test_numpy_expm_matches_scipy_on_every_pade_degree():
    """model.expm (numpy only, so that a cached sweep never imports scipy) against
    scipy.linalg.expm; the norms cover each Pade degree (3, 5, 7, 9) and scaling-squaring."""
    from securetrack_cli.model.linalg import expm

    rng = np.random.default_rng(7)
    for norm in (1e-3, 0.1, 0.5, 1.5, 4.0, 30.0):
        for n in (1, 2, 5, 12, 16):
            x = rng.standard_normal((n, n))
            if n > 2:
                x *= rng.random((n, n)) < 0.4  # sparse, like the ZOH block matrix
            x *= norm / max(np.abs(x).sum(axis=0).max(), 1e-300)
            ref = scipy.linalg.expm(x)
            np.testing.assert_allclose(expm(x), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    ac, bc = continuous_linearisation(QuadrotorParams())
    aug = np.zeros((16, 16))
    aug[:12, :12], aug[:12, 12:] = ac, bc
    np.testing.assert_allclose(np.hstack(zoh(ac, bc, 0.1)), scipy.linalg.expm(aug * 0.1)[:12],
                               rtol=1e-13, atol=1e-15)


def test_balance_scaling_matches_lapack_gebal():
    """model.balance_scaling against scipy.linalg.matrix_balance (LAPACK dgebal, job 'S')."""
    from securetrack_cli.model.linalg import balance_scaling

    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 13))
        a = rng.standard_normal((n, n)) * np.exp(rng.uniform(-10, 10, (n, 1))) \
            * np.exp(rng.uniform(-10, 10, (1, n)))
        a *= rng.random((n, n)) < 0.7
        ref = scipy.linalg.matrix_balance(a, permute=False, separate=True)[1][0]
        np.testing.assert_array_equal(balance_scaling(a), ref)
    a, _ = linear_model()
    np.testing.assert_array_equal(
        balance_scaling(a), scipy.linalg.matrix_balance(a, permute=False, separate=True)[1][0])
