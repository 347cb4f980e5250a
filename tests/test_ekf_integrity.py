"""Integrity attacks past hover: the spoofer, the residual detector and its reactions with
the trajectory controller and the extended Kalman filter on the nonlinear plant, in the
one numpy loop. Against a plain EKF loop written here (no detector), the chi2 level
(binomial), and a rejected huge bias against the GPS lost over the same steps."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from securetrack_cli.scenario.load import load_config
from securetrack_cli.simulation.flatness import step_with_jacobian
from securetrack_cli.simulation.inputs import SensorLayout, SimulationInputs, square_root_factor, draw_runs
from securetrack_cli.simulation.ltv import TrajectoryTracker
from securetrack_cli.simulation.montecarlo import simulate_batch
from securetrack_cli.simulation.spoof import Detector, Integrity, Spoof

ROOT = Path(__file__).resolve().parents[1]
GPS_ONLY = (0.0, 1.0)


@pytest.fixture(scope="module")
def flight():
    base = load_config(ROOT / "configs" / "nonlinear-demo.yaml")
    inputs = dataclasses.replace(SimulationInputs.from_scenario(base), duration=4.0)
    layout = SensorLayout.build(inputs.system, 0)
    return inputs, TrajectoryTracker.build(inputs), layout


def _draws(inputs, layout, runs, seed=11):
    return draw_runs(seed, runs, range(runs), inputs.A.shape[0], layout.b_max, inputs.steps)


def _plain_ekf(inputs, tracker, modes, draws, layout):
    """The EKF closed loop written out on its own: u = ff_k - K_k x^, the update of each
    step's mode (eqs. 17-19), x^+ = f(x^_f, u), Pi+ = F Pi_f F' + W (F by the complex
    step), x+ = f(x, u) + w."""
    steps, (runs, n) = inputs.steps, draws.z0.shape
    fw = square_root_factor(np.asarray(inputs.W, float))
    x = draws.z0 @ square_root_factor(inputs.X0).T
    xhat = np.zeros((runs, n))
    pi = np.broadcast_to(np.asarray(inputs.X0, float), (runs, n, n)).copy()
    pos = list(inputs.position_index)
    position = np.empty((runs, steps + 1, len(pos)))
    trace = np.empty((runs, steps + 1))
    for r in range(runs):
        xr, xh, p = x[r], xhat[r], pi[r]
        for k in range(steps):
            position[r, k], trace[r, k] = xr[pos], np.trace(p)
            u = tracker.ff[k] - tracker.K[k] @ xh
            pat = layout.patterns.get(int(modes[r, k]))
            if pat is not None:
                cols = slice(None) if pat.columns is None else pat.columns
                y_innov = pat.c @ (xr - xh) + pat.f @ draws.zv[r, k][cols]
                s = pat.c @ p @ pat.c.T + pat.r
                gain = p @ pat.c.T @ np.linalg.inv(s)
                xh, p = xh + gain @ y_innov, p - gain @ pat.c @ p
            f_xh, jac, f_x = step_with_jacobian(xh[None], u[None], inputs.params,
                                                inputs.sample_time, xr[None])
            xh, p = f_xh[0], jac[0] @ p @ jac[0].T + inputs.W
            p = 0.5 * (p + p.T)
            xr = f_x[0] + fw @ draws.zw[r, k]
        position[r, steps], trace[r, steps] = xr[pos], np.trace(p)
    return position, trace


def test_without_attack_the_loop_is_the_plain_ekf_and_a_silent_detector_changes_nothing(flight):
    inputs, tracker, layout = flight
    draws = _draws(inputs, layout, 4)
    policy, alpha = (0.3, 0.6), 0.3
    base = simulate_batch(inputs, tracker, policy, alpha, 0, draws, "nonlinear", layout,
                          estimator="ekf")
    position, trace = _plain_ekf(inputs, tracker, base["sensor"], draws, layout)
    np.testing.assert_allclose(base["position"], position, rtol=0,
                               atol=1e-12 * np.abs(position).max())
    np.testing.assert_allclose(base["trace_cov"], trace, rtol=1e-12)
    # a chi2 detector that raises nothing (on_alarm none), and detector type none
    for det in (Detector("none", (0,)), Detector("chi2", (0,), level=0.05)):
        got = simulate_batch(inputs, tracker, policy, alpha, 0, draws, "nonlinear", layout,
                             estimator="ekf", integrity=Integrity(None, det))
        for key in ("position", "trace_cov", "cost", "sensor"):
            np.testing.assert_array_equal(got[key], base[key], err_msg=key)
        assert np.isfinite(got["statistic"][got["sensor"] != 0]).any()
        assert det.kind == "chi2" or not got["alarm"].any()


def test_chi2_alarms_near_its_level_under_the_ekf(flight):
    """No spoof, chi2 at level 0.05 on the GPS innovations of the EKF: the share of
    alarmed tested steps is within the binomial 99.99% interval, widened by 30% of the
    level each side because the EKF's S is that of a linearisation (the innovation is
    chi2 only to first order)."""
    inputs, tracker, layout = flight
    draws = _draws(inputs, layout, 40, seed=5)
    level = 0.05
    res = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, "nonlinear", layout,
                         estimator="ekf",
                         integrity=Integrity(None, Detector("chi2", (0,), level=level)))
    tested = np.isfinite(res["statistic"])
    n = int(tested.sum())
    assert n == draws.z0.shape[0] * inputs.steps        # alpha 0: the GPS at every step
    lo, hi = stats.binom.interval(0.9999, n, level)
    share = res["alarm"][tested].sum()
    assert lo - 0.3 * level * n <= share <= hi + 0.3 * level * n, (share, n)
    assert not res["alarm"][~tested].any()


def test_reject_under_a_huge_bias_is_the_gps_lost_over_the_window_under_the_ekf(flight):
    """GPS only, no jammer: a 1e6 m bias on x and y over steps [10, 30), rejected at every
    spoofed step, leaves the EKF the runs of a GPS lost over [10, 30) (a jammer of rate 1
    there, jam loss): the same estimate, covariance and flight."""
    inputs, tracker, layout = flight
    draws = _draws(inputs, layout, 6, seed=9)
    start, stop = 10, 30
    gps = inputs.system.sensors[0]
    ix, iy = inputs.position_index[:2]
    rows = np.sort([int(np.argmax(np.abs(gps.c[:, ix]))), int(np.argmax(np.abs(gps.c[:, iy])))])
    spoof = Spoof(0, rows, "bias", start, stop, start * inputs.sample_time,
                  np.array([1e6, 1e6]), None)
    det = Detector("chi2", (0,), level=1e-12, on_alarm="reject")
    rej = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, "nonlinear", layout,
                         estimator="ekf", integrity=Integrity(spoof, det))
    k = np.arange(inputs.steps)
    lost = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, "nonlinear", layout,
                          estimator="ekf",
                          alpha_true=np.where((k >= start) & (k < stop), 1.0, 0.0))
    window = (k >= start) & (k < stop)
    assert rej["alarm"][:, window].all() and not rej["alarm"][:, ~window].any()
    np.testing.assert_allclose(rej["trace_cov"], lost["trace_cov"], rtol=1e-9)
    np.testing.assert_allclose(rej["position"], lost["position"], rtol=0, atol=1e-8)
    # and the loss shows: the covariance grows over the window, as a jammed GPS's does
    tc = rej["trace_cov"]
    assert np.all(tc[:, stop] > 2 * tc[:, start])


def test_a_covariance_that_is_not_positive_definite_is_not_tested():
    """The whitening z = L^-1 r (S = L L'): per run as scipy's Cholesky gives it, and NaN
    (no test, no crash) for a run whose S lost positive definiteness."""
    from scipy.linalg import cholesky, solve_triangular

    from securetrack_cli.simulation.flight import whitened

    rng = np.random.default_rng(0)
    m = rng.normal(size=(3, 4, 4))
    s = m @ np.swapaxes(m, 1, 2) + 0.1 * np.eye(4)
    s[1] = np.diag([1.0, -1e-3, 2.0, 3.0])
    r = rng.normal(size=(3, 4))
    z = whitened(s, r)
    assert np.isnan(z[1]).all()
    for i in (0, 2):
        want = solve_triangular(cholesky(s[i], lower=True), r[i], lower=True)
        np.testing.assert_allclose(z[i], want, rtol=1e-12)
    np.testing.assert_allclose(whitened(s[[0, 2]], r[[0, 2]]), z[[0, 2]], rtol=1e-12)


def test_switch_under_the_ekf_flies_the_camera_for_the_hold_after_an_alarm(flight):
    """GPS only, a 5 m bias on x and y from step 10 (50 noise deviations): the alarm at
    step 10 switches to the camera (D = 0: a one-step cycle) for steps 11..15 (hold 5),
    then the GPS is back and alarms again at once; the camera's steps are not tested."""
    inputs, tracker, layout = flight
    draws = _draws(inputs, layout, 3, seed=4)
    spoof = Spoof(0, np.array([0, 1]), "bias", 10, inputs.steps, 1.0, np.array([5.0, 5.0]),
                  None)
    det = Detector("chi2", (0,), level=1e-12, on_alarm="switch", hold=5, switch_to=1)
    res = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, "nonlinear", layout,
                         estimator="ekf", integrity=Integrity(spoof, det))
    camera = set(np.asarray(layout.code[1]).ravel().tolist())
    gps = set(np.asarray(layout.code[0]).ravel().tolist())
    flown = res["sensor"].astype(int)
    assert np.isin(flown[:, :11], list(gps)).all()
    assert np.isin(flown[:, 11:16], list(camera)).all()
    assert np.isin(flown[:, 16], list(gps)).all() and res["alarm"][:, 16].all()
    assert not res["alarm"][:, :10].any() and res["alarm"][:, 10].all()
    assert np.isnan(res["statistic"][:, 11:16]).all()
    assert np.all(np.isfinite(res["position"]))
