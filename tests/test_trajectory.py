"""The trajectory controller: the flatness nominal against the continuous dynamics, the
complex-step Jacobians of the step against central differences and the hover
linearisation, the time-varying LQR against scipy's steady solution and against the
tracker of Lemma 4.2 it reduces to."""
from __future__ import annotations

import dataclasses

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from securetrack_cli.model.quadrotor import (QuadrotorParams, continuous_dynamics,
                                             linear_model)
from securetrack_cli.scenario.load import default_scenario
from securetrack_cli.simulation import flatness
from securetrack_cli.simulation.inputs import SimulationInputs
from securetrack_cli.simulation.ltv import TrajectoryTracker, forgetting_steps, tv_lqr
from securetrack_cli.simulation.plant import nonlinear_step
from securetrack_cli.simulation.tracker import Tracker, circle_on_states, circle_reference

PARAMS = QuadrotorParams()


def _nominal(period: float, steps: int = 300, radius: float = 30.0):
    d = circle_reference((0.0, 0.0, 30.0), radius, period, 0.1, steps)
    flat = flatness.circle_flat_outputs(d, (0, 1, 2), (0.0, 0.0, 30.0), radius, period, 0.1)
    return d, flatness.flat_nominal(flat, PARAMS)


@pytest.mark.parametrize("period", [120.0, 60.0, 30.0])
def test_flatness_nominal_satisfies_the_continuous_dynamics(period):
    d, (x, xdot, u) = _nominal(period)
    np.testing.assert_array_equal(x[:, :3], d[:, :3])          # the positions are d's
    np.testing.assert_allclose(x[:, 6:9], d[:, 6:9], atol=1e-12)
    for k in range(0, x.shape[0], 11):
        np.testing.assert_allclose(continuous_dynamics(x[k], u[k], PARAMS), xdot[k],
                                   rtol=0, atol=1e-9)
    # the steady tilt: the horizontal force m a + D v (|a| = r w^2 normal to |v| = r w)
    # against m g, constant on a uniform circle, as the thrust
    m, g, w = PARAMS.mass, PARAMS.gravity, 2 * np.pi / period
    horizontal = 30.0 * w * np.hypot(m * w, PARAMS.drag[0])
    tilt = np.arccos(np.cos(x[:, 3]) * np.cos(x[:, 4]))
    np.testing.assert_allclose(tilt, np.arctan2(horizontal, m * g), rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[:, 0], np.hypot(horizontal, m * g), rtol=1e-13)


def test_jacobians_equal_central_differences():
    _, (x, _, u) = _nominal(30.0, steps=20)
    rng = np.random.default_rng(3)
    xs = x[[3, 11]] + 0.05 * rng.standard_normal((2, 12))
    us = flatness.hover_deviation(u[[3, 11]], PARAMS) + 0.01 * rng.standard_normal((2, 4))
    a, b = flatness.step_jacobians(xs, us, PARAMS, 0.1)
    h = 1e-6
    for i in range(2):
        num_a = np.empty((12, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            num_a[:, j] = (nonlinear_step(xs[i:i + 1] + e, us[i:i + 1], PARAMS, 0.1)
                           - nonlinear_step(xs[i:i + 1] - e, us[i:i + 1], PARAMS, 0.1))[0] / (2 * h)
        num_b = np.empty((12, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            num_b[:, j] = (nonlinear_step(xs[i:i + 1], us[i:i + 1] + e, PARAMS, 0.1)
                           - nonlinear_step(xs[i:i + 1], us[i:i + 1] - e, PARAMS, 0.1))[0] / (2 * h)
        np.testing.assert_allclose(a[i], num_a, rtol=0, atol=1e-6 * max(1, np.abs(a[i]).max()))
        np.testing.assert_allclose(b[i], num_b, rtol=0, atol=1e-6 * max(1, np.abs(b[i]).max()))
    # the step beside the Jacobian is the step itself, its Jacobian the same
    f, jac, other = flatness.step_with_jacobian(xs, us, PARAMS, 0.1, xs[::-1])
    np.testing.assert_allclose(f, nonlinear_step(xs, us, PARAMS, 0.1), rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(other, nonlinear_step(xs[::-1], us, PARAMS, 0.1), rtol=1e-14,
                               atol=1e-12)
    np.testing.assert_allclose(jac, a, rtol=1e-13, atol=1e-13)


def test_jacobians_at_hover_are_the_zoh_matrices_to_the_discretisation():
    """At hover the step's Jacobians are RK4's approximation of the ZOH of the hover
    linearisation: close, and 16 times closer with twice the substeps (fourth order)."""
    ah, bh = linear_model(PARAMS)
    zero_x, zero_u = np.zeros((1, 12)), np.zeros((1, 4))
    errs = []
    for substeps in (4, 8):
        a, b = flatness.step_jacobians(zero_x, zero_u, PARAMS, 0.1, substeps=substeps)
        errs.append((np.abs(a[0] - ah).max() / np.abs(ah).max(),
                     np.abs(b[0] - bh).max() / np.abs(bh).max()))
    assert max(errs[0]) < 1e-6
    for coarse, fine in zip(*errs):
        assert 12 < coarse / fine < 20


def _paper_inputs(**kw) -> SimulationInputs:
    return dataclasses.replace(SimulationInputs.from_scenario(default_scenario()), **kw)


def test_point_reference_gains_converge_to_the_steady_lqr_gain():
    inputs = _paper_inputs()
    steps, horizon = 200, 200 + forgetting_steps(inputs.A, inputs.B, inputs.Q, inputs.R)
    point = np.zeros(12)
    point[:3] = (3.0, -2.0, 30.0)
    x_nom = np.broadcast_to(point, (horizon + 1, 12))
    tr = TrajectoryTracker.from_nominal(x_nom, np.zeros((horizon, 4)), x_nom[:steps + 2],
                                        steps, inputs.Q, inputs.R, PARAMS, 0.1)
    a, b = flatness.step_jacobians(point[None], np.zeros((1, 4)), PARAMS, 0.1)
    s = scipy.linalg.solve_discrete_are(a[0], b[0], inputs.Q, inputs.R)
    k_ss = np.linalg.solve(b[0].T @ s @ b[0] + inputs.R, b[0].T @ s @ a[0])
    np.testing.assert_allclose(tr.K, np.broadcast_to(k_ss, tr.K.shape), rtol=0,
                               atol=1e-9 * np.abs(k_ss).max())
    # hovering at the point: the input holds it, u = K point (the defect is rounding)
    np.testing.assert_allclose(tr.ff, np.broadcast_to(k_ss @ point, tr.ff.shape), atol=1e-8)
    # and the horizon's end is where the gains differ (S_H = Q, not the steady S)
    full = tv_lqr(np.repeat(a, horizon, 0), np.repeat(b, horizon, 0), np.zeros((horizon, 12)),
                  inputs.Q, inputs.R, inputs.Q)
    assert np.abs(full.K[-1] - k_ss).max() > 1e-3


def test_time_invariant_model_reproduces_the_tracker_of_lemma_4_2():
    """A_k = A, B_k = B, x_nom = d, u_nom = 0 and the steady S at the end: the recursion
    of ltv is eqs. (9)-(11) and (15), the hover tracker's feed-forward and gain."""
    inputs = _paper_inputs(duration=20.0, period=30.0)
    a, b = inputs.A, inputs.B
    tracker = Tracker.build(inputs)
    steps = inputs.steps
    extra = forgetting_steps(a, b, inputs.Q, inputs.R)
    d = circle_on_states(inputs.center, inputs.radius, inputs.period, 0.1, steps + extra, 12,
                         inputs.position_index, inputs.velocity_index)
    horizon = d.shape[0] - 1
    c = d[:-1] @ a.T - d[1:]
    lqr = tv_lqr(np.broadcast_to(a, (horizon, 12, 12)), np.broadcast_to(b, (horizon, 12, 4)),
                 c, inputs.Q, inputs.R, tracker.S)
    np.testing.assert_allclose(lqr.q[:steps + 2], tracker.qff, rtol=0,
                               atol=1e-12 * np.abs(tracker.qff).max())
    np.testing.assert_allclose(lqr.K[:steps], np.broadcast_to(tracker.K, (steps, 4, 12)),
                               rtol=0, atol=1e-12 * np.abs(tracker.K).max())
    ff = np.einsum("kij,kj->ki", lqr.K[:steps], d[:steps]) - lqr.h[:steps]
    np.testing.assert_allclose(ff, tracker.ff, rtol=0, atol=1e-12 * np.abs(d).max())


def test_one_lap_of_jacobians_repeated_is_the_whole_horizon():
    inputs = _paper_inputs(duration=3.0, period=20.0)
    tr = TrajectoryTracker.build(inputs)        # 200 steps per lap: one lap computed
    assert np.all(np.isfinite(tr.K)) and np.all(np.isfinite(tr.ff))
    horizon = tr.x_nom.shape[0] - 1 + forgetting_steps(inputs.A, inputs.B, inputs.Q, inputs.R)
    d = circle_reference(inputs.center, inputs.radius, inputs.period, 0.1, horizon)
    flat = flatness.circle_flat_outputs(d, (0, 1, 2), inputs.center, inputs.radius,
                                        inputs.period, 0.1)
    x_nom, _, u = flatness.flat_nominal(flat[:, :horizon + 1], PARAMS)
    full = TrajectoryTracker.from_nominal(x_nom, flatness.hover_deviation(u[:horizon], PARAMS),
                                          d, inputs.steps, inputs.Q, inputs.R, PARAMS, 0.1)
    np.testing.assert_allclose(tr.K, full.K, rtol=0, atol=1e-10 * np.abs(full.K).max())
    np.testing.assert_allclose(tr.ff, full.ff, rtol=0, atol=1e-10 * np.abs(full.ff).max())


@pytest.mark.parametrize("wait", [0, 1])
def test_periodic_bound_with_a_constant_lap_is_j_est(wait):
    """J_traj with A_k = A for every k is the fixed point of eq. (22): the plain
    reference's J_est."""
    from securetrack_cli.bound.periodic import j_est_periodic
    from securetrack_cli.bound.reference import j_est_reference_general
    from securetrack_cli.simulation.inputs import as_policy

    system = default_scenario().system()
    P = as_policy((0.3, 0.6), 2)
    lap = np.broadcast_to(system.a, (3, 12, 12))
    np.testing.assert_allclose(j_est_periodic(system, P, 0.2, wait, lap, tol=1e-12),
                               j_est_reference_general(system, P, 0.2, wait, tol=1e-12),
                               rtol=1e-9)


def test_periodic_bound_along_a_fast_lap_exceeds_the_hover_bound():
    """Along a 30 s lap the tilted A_k couple the axes the hover model keeps apart: the
    estimate is harder, the lap's average bound above J_est (and finite)."""
    from securetrack_cli.bound.periodic import j_est_periodic
    from securetrack_cli.bound.solve import j_est_matrices
    from securetrack_cli.scenario.load import load_config
    from securetrack_cli.simulation.inputs import as_policy
    from securetrack_cli.simulation.ltv import lap_jacobians

    sc = load_config(Path(__file__).resolve().parents[1] / "configs" / "nonlinear-demo.yaml")
    inputs = dataclasses.replace(SimulationInputs.from_scenario(sc), period=10.0)
    lap = lap_jacobians(inputs)
    assert lap.shape == (100, 12, 12)
    P = as_policy((0.3, 0.6), 2)
    j_hover = float(j_est_matrices(sc.system(), P[None], alpha=0.2, wait=0)[0])
    j_lap = j_est_periodic(sc.system(), P, 0.2, 0, lap)
    assert j_hover < j_lap < 2 * j_hover
