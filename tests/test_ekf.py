"""The extended Kalman filter and the time-varying closed loop: on the linear plant the
numpy loop is the compiled Kalman filter's Monte Carlo; on an exact trajectory of the
nonlinear step, with no noise and the exact initial state, it stays on it; on the
nonlinear plant's fast lap it beats the hover controller and filter."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from securetrack_cli.scenario.load import default_scenario, load_config
from securetrack_cli.simulation.inputs import Draws, SensorLayout, SimulationInputs, draw_runs
from securetrack_cli.simulation.ltv import TrajectoryTracker
from securetrack_cli.simulation.montecarlo import policy_summaries, run_policies, simulate_batch
from securetrack_cli.simulation.plant import nonlinear_step
from securetrack_cli.simulation.tracker import Tracker

ROOT = Path(__file__).resolve().parents[1]


def test_ekf_on_the_linear_plant_is_the_kalman_filter():
    inputs = dataclasses.replace(SimulationInputs.from_scenario(default_scenario()),
                                 duration=20.0)
    tracker = Tracker.build(inputs)
    layout = SensorLayout.build(inputs.system, 1)
    draws = draw_runs(5, 6, range(6), 12, layout.b_max, inputs.steps)
    kf = simulate_batch(inputs, tracker, (0.3, 0.6), 0.3, 1, draws, "linear", layout)
    ekf = simulate_batch(inputs, tracker, (0.3, 0.6), 0.3, 1, draws, "linear", layout,
                         estimator="ekf")
    assert set(kf) == set(ekf)
    for key in ("sensor", "attack"):
        np.testing.assert_array_equal(kf[key], ekf[key])
    for key in ("position", "error", "trace_cov", "cost"):
        scale = np.abs(kf[key]).max()
        np.testing.assert_allclose(ekf[key], kf[key], rtol=0, atol=1e-12 * scale, err_msg=key)


def test_noise_free_run_on_an_exact_trajectory_stays_on_it():
    """The reference is a trajectory of the discrete nonlinear step itself (from hover at
    the origin, a smooth input that tilts and climbs): with x(0) = x^(0) = 0 and no noise
    the TV-LQR's feed-forward flies it and the EKF follows it exactly."""
    base = load_config(ROOT / "configs" / "nonlinear-demo.yaml")
    inputs = dataclasses.replace(SimulationInputs.from_scenario(base), duration=10.0)
    params, steps = inputs.params, inputs.steps
    horizon = steps + 30
    t = np.arange(horizon) * 0.1
    u_ref = np.stack([0.3 * np.sin(0.4 * t), 2e-4 * np.sin(0.7 * t), 3e-4 * np.cos(0.5 * t) - 3e-4,
                      1e-4 * np.sin(0.3 * t)], axis=1)
    x_ref = np.zeros((horizon + 1, 12))
    for k in range(horizon):
        x_ref[k + 1] = nonlinear_step(x_ref[k:k + 1], u_ref[k:k + 1], params, 0.1)[0]
    assert np.abs(x_ref[:, 3:5]).max() > 0.05          # far enough from hover to matter
    tracker = TrajectoryTracker.from_nominal(x_ref, u_ref, x_ref[:steps + 2], steps,
                                             inputs.Q, inputs.R, params, 0.1)
    layout = SensorLayout.build(inputs.system, 0)
    runs = 2
    zero = Draws(np.zeros((runs, 12)), np.zeros((runs, steps)), np.zeros((runs, steps)),
                 np.zeros((runs, steps, 12)), np.zeros((runs, steps, layout.b_max)))
    for policy in ((0.0, 1.0), (0.5, 0.5)):   # GPS, switching (with jammed steps)
        out = simulate_batch(inputs, tracker, policy, 0.3, 0, zero, "nonlinear", layout,
                             estimator="ekf")
        assert out["error"].max() < 1e-9, policy


def test_trajectory_ekf_runs_do_not_depend_on_the_chunking():
    base = load_config(ROOT / "configs" / "nonlinear-demo.yaml")
    inputs = dataclasses.replace(SimulationInputs.from_scenario(base), period=30.0,
                                 duration=2.0)
    res = [run_policies(inputs, {"pq": (0.3, 0.6)}, 0.2, 0, 5, 7, "nonlinear",
                        chunk_runs=chunk, controller="trajectory", estimator="ekf")
           for chunk in (5, 2)]
    for key in ("position", "trace_cov", "cost", "sensor"):
        np.testing.assert_array_equal(getattr(res[0].policies["pq"], key),
                                      getattr(res[1].policies["pq"], key))


@pytest.mark.slow
def test_fast_lap_trajectory_ekf_beats_hover_kf():
    """The worked example at a 30 s lap (a short version: 5 runs, one lap): for every
    policy of the example the trajectory controller with the EKF has the lower RMS error,
    and no more diverged runs."""
    base = load_config(ROOT / "configs" / "nonlinear-demo.yaml")
    inputs = dataclasses.replace(SimulationInputs.from_scenario(base), period=30.0,
                                 duration=30.0)
    policies = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "p=0.3,q=0.6": (0.3, 0.6)}
    rows = {}
    for flight in (("hover", "kf"), ("trajectory", "ekf")):
        res = run_policies(inputs, policies, 0.2, 0, 5, 2017, "nonlinear",
                           controller=flight[0], estimator=flight[1])
        rows[flight] = {r["policy"]: r for r in policy_summaries(res.time, res.policies)}
    for name in policies:
        hover, traj = rows[("hover", "kf")][name], rows[("trajectory", "ekf")][name]
        assert traj["diverged_runs"] <= hover["diverged_runs"], name
        assert traj["diverged_runs"] == 0, name
        assert not traj["rms_error"] >= hover["rms_error"], name   # NaN (diverged) loses
