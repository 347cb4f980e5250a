"""Tests of the closed-loop Monte Carlo (securetrack_cli.simulate)."""
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import EstimationProblem, Plant, System
from securetrack_cli.model import chain
from securetrack_cli.model import quadrotor as model
from securetrack_cli.simulation import montecarlo as sm
from securetrack_cli.simulation.inputs import SimulationInputs, draw_runs
from securetrack_cli.simulation.plain import kalman_covariances, simulate_plain
from securetrack_cli.simulation.plant import dynamics_batch, nonlinear_step
from securetrack_cli.simulation.tracker import Tracker
from securetrack_cli.workflows.parallel import chunk_mapper

EYE = np.eye(12)


def paper_inputs(**kw) -> SimulationInputs:
    """The paper's scenario: C = I, W = V1 = I, V2 = 4 I (Section V-B), Q = I, R = I."""
    a, b = model.linear_model()
    args = dict(A=a, B=b, C=EYE, W=EYE, V1=EYE, V2=4 * EYE, X0=0.01 * EYE, Q=EYE,
                R=np.eye(4), center=(0, 0, 30), radius=30, period=60, duration=60,
                sample_time=0.1)
    args.update(kw)
    return SimulationInputs.from_matrices(**args)


def _summaries(res) -> list[dict]:
    return sm.policy_summaries(res.time, res.policies)


# ----------------------------------------------------------------------------- pieces


def test_dynamics_batch_matches_model():
    rng = np.random.default_rng(0)
    params = model.QuadrotorParams()
    x = rng.standard_normal((25, 12)) * 0.6
    u = rng.standard_normal((25, 4)) + model.hover_input(params)
    ref = np.array([model.continuous_dynamics(xi, ui, params) for xi, ui in zip(x, u)])
    assert np.allclose(dynamics_batch(x, u, params), ref, rtol=1e-12, atol=1e-12)


def test_nonlinear_step_matches_solve_ivp():
    params = model.QuadrotorParams()
    rng = np.random.default_rng(1)
    x0 = rng.standard_normal(12) * 0.3
    du = np.array([0.3, 1e-3, -2e-3, 5e-4])
    u = du + model.hover_input(params)
    sol = solve_ivp(lambda t, x: model.continuous_dynamics(x, u, params), (0, 0.1), x0,
                    rtol=1e-11, atol=1e-12)
    x1 = nonlinear_step(x0[None], du[None], params, 0.1)[0]
    assert np.allclose(x1, sol.y[:, -1], rtol=0, atol=1e-6)
    # at hover with no input deviation nothing moves
    assert np.allclose(nonlinear_step(np.zeros((1, 12)), np.zeros((1, 4)), params, 0.1), 0)


def _plain_covariances(a, w, c, v1, v2, x0, modes, wait):
    """Eqs. (18)-(19) literally, one run and one step at a time."""
    m = chain.n_modes(wait)
    cs, rs = chain.mode_matrices(c, v1, v2, wait)
    out = np.empty((modes.shape[0], modes.shape[1] + 1))
    for i, path in enumerate(modes):
        pi = x0.copy()
        out[i, 0] = np.trace(pi)
        for k, r in enumerate(path):
            ck, rk = cs[r - 1], rs[r - 1]
            if r in (1, m):
                lt = ck @ pi @ ck.T + rk
                pi = a @ pi @ a.T + w - a @ pi @ ck.T @ np.linalg.inv(lt) @ ck @ pi @ a.T
            else:  # C_r = 0: no measurement
                pi = a @ pi @ a.T + w
            out[i, k + 1] = np.trace(pi)
    return out


@pytest.mark.parametrize("general_c", [False, True])
def test_covariance_recursion_vectorised_equals_loop(general_c):
    rng = np.random.default_rng(4)
    n, wait, runs, steps = 12, 2, 9, 60
    a, _ = model.linear_model()
    if general_c:   # dense C, W, V2 and a small random system
        n, b = 5, 3
        a = rng.standard_normal((n, n)) * 0.5
        c = rng.standard_normal((b, n))
        w = np.eye(n) + 0.1 * np.ones((n, n))
        v1, v2 = np.eye(b) * 0.5, np.eye(b) * 2 + 0.3 * np.ones((b, b))
    else:           # the quadrotor, C reading positions and attitude only
        c = EYE[:6]
        w, v1, v2 = EYE, np.eye(6), 4 * np.eye(6)
    x0 = 0.3 * np.eye(n)
    modes = chain.sample_modes(0.3, 0.5, wait, rng.random((runs, steps)) < 0.4,
                               rng.random((runs, steps)))
    assert {1, 2, 3, wait + 3} <= set(np.unique(modes))
    fast = kalman_covariances(a, w, c, v1, v2, x0, modes, wait)
    slow = _plain_covariances(a, w, c, v1, v2, x0, modes, wait)
    assert np.allclose(fast, slow, rtol=1e-10, atol=0)


GENTLE = dict(W=np.diag([1e-2] * 3 + [1e-6] * 3 + [1e-2] * 3 + [1e-6] * 3),
              V1=1e-2 * EYE, V2=4e-2 * EYE, X0=1e-4 * EYE,
              Q=np.diag([0.1] * 3 + [30.0] * 3 + [3.0] * 3 + [1.0] * 3),
              R=np.diag([1.0, 100.0, 100.0, 100.0]), period=120)


@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_vectorised_loop_equals_plain_loop(plant):
    inputs = paper_inputs(duration=20, **(GENTLE if plant == "nonlinear" else {}))
    draws = draw_runs(5, 10, [0, 3, 7], 12, 12, inputs.steps)
    tracker = Tracker.build(inputs)
    fast = sm.simulate_batch(inputs, tracker, (0.3, 0.6), 0.3, 1, draws, plant)
    slow = simulate_plain(inputs, (0.3, 0.6), 0.3, 1, draws, plant)
    assert np.all(np.isfinite(fast["position"]))
    for key in fast:
        assert np.allclose(fast[key], slow[key], rtol=1e-9, atol=1e-9), key


def test_draws_depend_only_on_the_run_index():
    full = draw_runs(11, 6, range(6), 12, 12, 50)
    part = draw_runs(11, 6, [4, 1], 12, 12, 50)
    for name in ("z0", "u_attack", "u_switch", "zw", "zv"):
        assert np.array_equal(getattr(part, name), getattr(full, name)[[4, 1]])


# ----------------------------------------------------------------------------- bound


def _steady_trace(inputs, p, q, alpha, wait, runs, seed):
    """Steady-state mean of tr(Pi_k) (second half of the steps) and its MC standard error."""
    steps = inputs.steps
    d = draw_runs(seed, runs, range(runs), 12, 12, steps)
    modes = chain.sample_modes(p, q, wait, d.attack(alpha), d.u_switch)
    c, v1, v2 = inputs.system.paper_matrices()[2:]
    tr = kalman_covariances(inputs.A, inputs.W, c, v1, v2, inputs.X0, modes, wait)[:, steps // 2 + 1:].mean(axis=1)
    return tr.mean(), tr.std(ddof=1) / np.sqrt(runs)


def test_gps_only_trace_is_within_one_percent_of_the_bound():
    """p = 0, q = 1, alpha = 0.2, D = 0: the bound of eq. (22) is nearly tight
    (measured: mean tr(Pi_k) / J_est = 0.999 +- 0.002)."""
    inputs = paper_inputs()
    j = bound.j_est_points(inputs.system, 0, 0.2, np.array([0.0]), np.array([1.0]))[0]
    mean, se = _steady_trace(inputs, 0.0, 1.0, 0.2, 0, 200, 1)
    assert abs(mean / j - 1) < 0.01
    assert se / j < 0.003


@pytest.mark.parametrize("p,q,alpha,wait", [(0.5, 0.5, 0.2, 0), (0.1, 0.9, 0.2, 3),
                                            (1.0, 1.0, 0.85, 0), (0.9, 0.1, 0.85, 3),
                                            (1.0, 0.0, 0.85, 3)])
def test_trace_below_bound_within_monte_carlo_error(p, q, alpha, wait):
    inputs = paper_inputs()
    j = bound.j_est_points(inputs.system, wait, alpha, np.array([p]), np.array([q]))[0]
    mean, se = _steady_trace(inputs, p, q, alpha, wait, 120, 2)
    assert mean <= j + 3 * se + 1e-9 * j
    # and the bound is close: measured mean / J 0.995-1.000 (Jensen gap of eq. 22 at most
    # 0.5 %, z = (mean - J) / se between -2.1 and 0.2); allowed: 1 % gap and 5 se
    assert mean >= (1 - 0.01) * j - 5 * se


# ----------------------------------------------------------------------------- Monte Carlo


@pytest.fixture(scope="module")
def low_attack():
    return sm.run_policies(paper_inputs(), {"optimal": (0.0, 1.0), "camera": (1.0, 0.0)},
                           alpha=0.2, wait=0, runs=60, seed=7)


def test_result_shapes_and_crn(low_attack):
    res = low_attack
    steps = 600
    assert res.time.shape == (steps + 1,) and res.time[-1] == pytest.approx(60)
    assert res.reference.shape == (steps + 1, 3)
    opt, cam = res.policies["optimal"], res.policies["camera"]
    assert opt.position.shape == (60, steps + 1, 3) and opt.error.shape == (60, steps + 1)
    assert opt.trace_cov.shape == (60, steps + 1) and opt.cost.shape == (60,)
    assert opt.sensor.shape == (60, steps) and opt.sensor.dtype == np.int8
    assert opt.attack.dtype == bool
    # common random numbers: same attacks and same x0 under every policy
    assert np.array_equal(opt.attack, cam.attack)
    assert np.array_equal(opt.position[:, 0], cam.position[:, 0])
    # 60 x 600 Bernoulli(0.2) draws: standard error sqrt(0.2 * 0.8 / 36000) = 0.0021
    n_draws = opt.attack.size
    assert abs(opt.attack.mean() - 0.2) < 5 * np.sqrt(0.2 * 0.8 / n_draws)
    assert set(np.unique(opt.sensor)) == {1, 2} and set(np.unique(cam.sensor)) <= {1, 2, 3}
    assert np.all(cam.sensor[:, 1:] == 3)
    assert np.allclose(opt.error, np.linalg.norm(opt.position - res.reference, axis=2))
    assert opt.J_bound == pytest.approx(bound.j_est_points(EstimationProblem.paper(), 0, 0.2, np.array([0.0]), np.array([1.0]))[0], rel=1e-9)


def test_low_attack_optimal_beats_camera(low_attack):
    rows = {r["policy"]: r for r in _summaries(low_attack)}
    assert rows["optimal"]["rms_error_settled"] < rows["camera"]["rms_error_settled"]
    assert rows["optimal"]["cost_ci95"][1] < rows["camera"]["cost_ci95"][0]
    for r in rows.values():
        lo, hi = r["cost_ci95"]
        assert lo < r["cost_mean"] < hi
        assert r["rms_error_settled"] < r["rms_error"]   # the start-up transient is excluded


def test_high_attack_camera_beats_gps():
    res = sm.run_policies(paper_inputs(), {"gps": (0.0, 1.0), "camera": (1.0, 0.0)},
                          alpha=0.85, wait=0, runs=40, seed=8)
    rows = {r["policy"]: r for r in _summaries(res)}
    assert rows["camera"]["rms_error_settled"] < rows["gps"]["rms_error_settled"]


def test_workers_and_chunking_do_not_change_results():
    inputs = paper_inputs(duration=10)
    pol = {"a": (0.0, 1.0), "b": (0.4, 0.7)}
    done = []
    one = sm.run_policies(inputs, pol, 0.5, 2, runs=30, seed=3, chunk_runs=30)
    two = sm.run_policies(inputs, pol, 0.5, 2, runs=30, seed=3, map_chunks=chunk_mapper(2), chunk_runs=8,
                          progress=done.append)
    assert sorted(done) == [6, 8, 8, 8]
    for name in pol:
        for key in ("position", "error", "trace_cov", "sensor", "attack", "cost"):
            assert np.array_equal(getattr(one.policies[name], key),
                                  getattr(two.policies[name], key)), (name, key)
    other = sm.run_policies(inputs, pol, 0.5, 2, runs=30, seed=4, chunk_runs=30)
    assert not np.array_equal(other.policies["a"].position, one.policies["a"].position)


def test_nonlinear_plant_tracks_the_circle():
    """The nonlinear rigid body (eqs. 25-26) under the linear LQG design. It needs a
    gentle tuning and little attitude noise (W = I of the linear study tumbles it; so do
    position weights ~1 on the 42 m start-up) and a slower circle (period 120 s, about
    18 deg of tilt against the drag). Measured with this set-up (8 and 64 runs): RMS
    position error for t >= 10 s 4.7-4.8 m (linear plant 3.1 m), for t >= 30 s 2.0 m
    (linear 1.6 m). Asserted: every run finite, and for t >= 10 s (these 8 runs: per-run
    RMS 4.11-5.19 m, mean 4.70 m, standard error 0.14 m; paired with the linear plant on the
    same draws the excess is 1.64 m, s.e. 0.064 m) below 4.70 + 5 s.e. = 5.4 m, and
    the excess over the linear plant in (0, 1.64 + 5 s.e.) = (0, 2.0) m."""
    inputs = paper_inputs(**GENTLE)
    res = sm.run_policies(inputs, {"gps": (0.0, 1.0)}, 0.2, 0, runs=8, seed=9,
                          plant="nonlinear")
    row = _summaries(res)[0]
    assert np.all(np.isfinite(res.policies["gps"].error))
    assert row["rms_error_settled"] < 5.4
    lin = _summaries(sm.run_policies(inputs, {"gps": (0.0, 1.0)}, 0.2, 0, runs=8, seed=9))[0]
    assert 0.0 < row["rms_error_settled"] - lin["rms_error_settled"] < 2.0


def test_from_scenario_and_validation():
    a, b = model.linear_model()
    mats = dict(A=a, B=b, C=EYE, W=EYE, V1=EYE, V2=4 * EYE, X0=0.01 * EYE)
    scen = SimpleNamespace(
        matrices=lambda: mats, initial=mats["X0"],
        plant=lambda: Plant(a, b, 0.1, model.STATE_NAMES, quadrotor=model.QuadrotorParams()),
        system=lambda: System.paper(a, EYE, EYE, EYE, 4 * EYE),
        simulation=SimpleNamespace(center=(0.0, 0.0, 30.0), radius=30.0, period=60.0,
                                   duration=30.0, runs=10, seed=1, plant="linear",
                                   Q=EYE, R=np.eye(4)))
    inp = SimulationInputs.from_scenario(scen)
    assert inp.steps == 300 and inp.sample_time == 0.1
    assert np.array_equal(inp.A, a) and np.array_equal(inp.system.paper_matrices()[4], 4 * EYE)
    assert np.array_equal(inp.X0, 0.01 * EYE)  # the scenario's initial covariance
    with pytest.raises(ValueError):
        SimulationInputs.from_matrices(**{**mats, "Q": EYE, "R": np.eye(3)})
    with pytest.raises(ValueError):
        sm.run_policies(inp, {"x": (0.0, 0.0)}, 0.2, 0, 2, 1)
    with pytest.raises(ValueError):
        sm.run_policies(inp, {"x": (0.0, 1.0)}, 0.2, 0, 2, 1, plant="quantum")


def test_nonlinear_divergence_is_reported_not_raised():
    """With the linear study's tuning (Q = I, R = I, W = I) the 42 m start-up demands tilts
    beyond 90 deg: the rigid body tumbles. Such runs become NaN and are counted."""
    res = sm.run_policies(paper_inputs(duration=20), {"gps": (0.0, 1.0)}, 0.2, 0, runs=2,
                          seed=1, plant="nonlinear")
    row = _summaries(res)[0]
    assert row["diverged_runs"] == 2 and np.isnan(row["rms_error"])
    lin = _summaries(sm.run_policies(paper_inputs(duration=20), {"gps": (0.0, 1.0)}, 0.2, 0,
                                     runs=2, seed=1))[0]
    assert lin["diverged_runs"] == 0


def test_sample_time_must_match_the_model():
    with pytest.raises(ValueError, match="sample_time"):
        paper_inputs(sample_time=0.05)
