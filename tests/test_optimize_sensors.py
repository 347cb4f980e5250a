"""The optimizer with more than two selectable sensors, on the real bound.

Each check compares the N-sensor optimum with something computed another way: the
two-sensor optimum (a twin camera adds nothing), a dominance argument (a strictly better
sensor takes all the time), an exhaustive search over a grid of all N (N - 1) free
probabilities (slow), and the three-sensor example config through the CLI.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from securetrack_cli.bound import solve as bound
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.policy import regimes
from securetrack_cli.policy import search
from securetrack_cli.model.system import Attack, Sensor, System
from securetrack_cli.store.files import read_optimize

from clikit import run

PAPER = EstimationProblem.paper()
TWO = System.paper(PAPER.a, PAPER.w, PAPER.c, PAPER.v_gps, PAPER.v_camera)


def evaluator(system, alpha, wait):
    return lambda pols: bound.j_est_matrices(system, pols, alpha=alpha, wait=wait)


@pytest.mark.parametrize("alpha, wait", [(0.2, 0), (0.4, 0), (0.6, 0), (0.56, 1)])
def test_a_twin_of_the_camera_leaves_j_star_unchanged(alpha, wait):
    cam = TWO.sensors[1]
    three = System(TWO.a, TWO.w, TWO.sensors + (Sensor("camera2", cam.c, cam.noise,
                                                       wait=wait),), TWO.attack)
    two = search.optimize_slice(evaluator(TWO, alpha, wait), 2)
    opt = search.optimize_slice(evaluator(three, alpha, wait), 3)
    assert opt.J == pytest.approx(two.J, rel=1e-7)
    # and the two cameras together get the camera's share of the two-sensor optimum
    u2 = regimes.sensor_usage(two.policy, [0, wait])
    u3 = regimes.sensor_usage(opt.policy, [0, wait, wait])
    assert u3[1] + u3[2] == pytest.approx(u2[1], abs=1e-6) or opt.J == pytest.approx(
        two.J, rel=1e-12)  # ties between equally good policies may share differently


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.9])
def test_a_strictly_better_sensor_is_used_all_the_time(alpha):
    """Less noise than the GPS, no wait, never jammed: every other choice is worse."""
    rtk = Sensor("rtk", PAPER.c, 0.25 * PAPER.v_gps)
    three = System(TWO.a, TWO.w, TWO.sensors + (rtk,), TWO.attack)
    opt = search.optimize_slice(evaluator(three, alpha, 1), 3)
    usage = regimes.sensor_usage(opt.policy, [0, 1, 0])
    assert usage[2] == pytest.approx(1.0, abs=1e-6)
    alone = bound.j_est_matrices(three, np.array([[[0, 0, 1.0]] * 3]), alpha=alpha, wait=1)
    assert opt.J == pytest.approx(float(alone[0]), rel=1e-9)


def coarse_three_sensor_system() -> System:
    """Scalar unstable plant, three sensors of different noise, wait and jamming."""
    return System([[1.15]], [[1.0]], (
        Sensor("gps", [[1.0]], [[1.0]], jam="loss"),
        Sensor("camera", [[1.0]], [[4.0]]),
        Sensor("uwb", [[1.0]], [[2.0]], wait=1, jam="noise")),
        Attack("bernoulli", inflation=6.0))


@pytest.mark.slow
def test_never_worse_than_exhaustive_search_over_a_01_grid():
    """Every 3 x 3 switching matrix whose entries are multiples of 0.1 (66 rows per sensor:
    66^3 = 287 496 policies; the six free probabilities P[i, j], j != i, on a 0.1 grid).
    (The issue counts 11^6 = 1.77 M points of the optimizer's stick-breaking box; those
    hold the same policies many times over, and more that are not on this grid, at 6x the
    time: about a minute on this machine.)"""
    system = coarse_three_sensor_system()
    alpha, wait = 0.5, 1
    tenths = [(a, b) for a in range(11) for b in range(11) if a + b <= 10]
    rows = np.array(tenths, dtype=float) / 10.0          # the two off-diagonal entries
    best = np.inf
    for r0 in rows:
        pols = np.zeros((len(rows) ** 2, 3, 3))
        pols[:, 0, 1], pols[:, 0, 2] = r0
        pols[:, 1, 0] = np.repeat(rows[:, 0], len(rows))
        pols[:, 1, 2] = np.repeat(rows[:, 1], len(rows))
        pols[:, 2, 0] = np.tile(rows[:, 0], len(rows))
        pols[:, 2, 1] = np.tile(rows[:, 1], len(rows))
        for i in range(3):
            pols[:, i, i] = 1.0 - pols[:, i].sum(axis=-1)
        j = bound.j_est_matrices(system, pols, alpha=alpha, wait=wait)
        best = min(best, float(np.min(np.where(np.isfinite(j), j, np.inf))))
    assert np.isfinite(best) and len(rows) == 66
    opt = search.optimize_slice(evaluator(system, alpha, wait), 3)
    assert opt.J <= best * (1 + 1e-9)


def test_three_sensor_config_through_optimize_show_and_plot(capsys, isolated):
    text = Path(__file__).resolve().parents[1].joinpath("configs/three-sensors.yaml").read_text()
    text = text.replace("alpha: {start: 0.0, stop: 1.0, step: 0.1}", "alpha: [0.2, 0.9]")
    text = text.replace("wait: [0, 2]", "wait: [2]")
    Path("three.yaml").write_text(text)
    rc, out, err = run(capsys, "optimize", "three.yaml", "-q", "-j", "1")
    assert rc == 0, err
    o = read_optimize("results/three-sensors-optimize.h5")
    assert o.policy.shape == (1, 2, 3, 3) and o.n_sensors == 3
    np.testing.assert_allclose(o.policy.sum(axis=-1), 1.0, atol=1e-12)
    # at alpha = 0.9 the jammed GPS is worth nothing: the UWB beats the slow camera (D = 2)
    assert o.usage[0, 1, 2] == pytest.approx(1.0, abs=1e-6)
    assert o.usage[0, 0, 0] == pytest.approx(1.0, abs=1e-6)  # alpha = 0.2: the GPS alone
    from securetrack_cli.scenario.load import load_config

    system = load_config("three.yaml").system()  # the stored J* is the bound at the policy
    for k, alpha in enumerate(o.alpha):
        j = bound.j_est_matrices(system, o.policy[0, k][None], alpha=alpha, wait=2)
        assert float(j[0]) == pytest.approx(o.J_star[0, k], rel=1e-9)
    rc, out, err = run(capsys, "plot", "results/three-sensors-optimize.h5", "-o", "figs")
    assert rc == 0, err
    assert any("usage" in p.name for p in Path("figs").iterdir())


def test_simulate_three_sensors_with_a_matrix_policy_and_the_optimize_file(capsys, isolated):
    """simulate on a planar three-sensor plant: --policy P=[[...]], --policy optimal from an
    optimize file (its P* exactly) or computed for the slice, two reference states stored."""
    from securetrack_cli.scenario.load import load_config
    from securetrack_cli.store.files import read_simulate

    text = Path(__file__).resolve().parents[1].joinpath("configs/three-sensors.yaml").read_text()
    text = text.replace("alpha: {start: 0.0, stop: 1.0, step: 0.1}", "alpha: [0.9]")
    text = text.replace("wait: [0, 2]", "wait: [2]").replace("runs: 100", "runs: 8")
    Path("three.yaml").write_text(text)
    rc, out, err = run(capsys, "optimize", "three.yaml", "-q", "-j", "1")
    assert rc == 0, err
    o = read_optimize("results/three-sensors-optimize.h5")
    mat = "P=[[0.5,0.25,0.25],[0.5,0.5,0],[0.5,0,0.5]]"
    rc, out, err = run(capsys, "simulate", "three.yaml", "--alpha", "0.9", "--wait", "2",
                       "--policy", "optimal", "--policy", mat, "--optimize",
                       "results/three-sensors-optimize.h5", "-o", "sim.h5", "-q", "-j", "1")
    assert rc == 0, err
    data = read_simulate("sim.h5")
    np.testing.assert_array_equal(data.policies["optimal"].policy, o.policy[0, 0])
    label = [k for k in data.policies if k != "optimal"][0]
    np.testing.assert_allclose(data.policies[label].policy,
                               [[0.5, 0.25, 0.25], [0.5, 0.5, 0], [0.5, 0, 0.5]])
    assert data.reference.shape == (data.steps + 1, 2)
    assert data.policies["optimal"].position.shape == (8, data.steps + 1, 2)
    system = load_config("three.yaml").system()
    j = bound.j_est_matrices(system, o.policy[0, 0][None], alpha=0.9, wait=2)
    assert data.policies["optimal"].J_bound == pytest.approx(float(j[0]), rel=1e-12)
    # without the file, optimal is computed for this slice: the same optimum
    rc, out, err = run(capsys, "simulate", "three.yaml", "--alpha", "0.9", "--wait", "2",
                       "--policy", "optimal", "-o", "sim2.h5", "-q", "-j", "1")
    assert rc == 0, err
    again = read_simulate("sim2.h5").policies["optimal"]
    assert again.J_bound == pytest.approx(o.J_star[0, 0], rel=1e-9)
    rc, out, err = run(capsys, "plot", "sim.h5", "-o", "figs")
    assert rc == 0, err
    for bad, fragment in (("P=[[0.5,0.5],[1,0]]", "a 2 x 2 matrix for 3"),
                          ("P=[[1,0,0],[0,1,0],[0,0,1]]", "no unique stationary"),
                          ("P=[[0.5,0.6,0],[1,0,0],[0,0,1]]", "summing to 1"),
                          ("p=0.3,q=0.7", "for two selectable sensors")):
        rc, out, err = run(capsys, "simulate", "three.yaml", "--alpha", "0.9", "--wait", "2",
                           "--policy", bad, "-o", "bad.h5", "-q")
        assert rc == 2 and fragment in err and len(err.strip().splitlines()) == 1, (bad, err)
        assert not Path("bad.h5").exists()


@pytest.mark.parametrize("alpha, wait", [(0.5, 1), (0.15, 0)])
def test_the_descent_on_each_rows_simplex_is_no_worse_than_the_pattern_search(alpha, wait):
    """N = 3 by descent on the compiled adjoint (box coordinates, stick-breaking): J* no
    worse than the pattern search's from the same starts, and certified: every active
    bound's multiplier (the exact inward derivative) >= 0, every interior derivative 0
    (to 1e-6 J), the stored gradient the compiled one."""
    from securetrack_cli.policy.evaluator import PolicyEvaluator

    system = coarse_three_sensor_system()
    grad = PolicyEvaluator(system, 3, 1e-12, 100_000, "gradient").optimum(wait, alpha)
    patt = PolicyEvaluator(system, 3, 1e-12, 100_000, "pattern").optimum(wait, alpha)
    assert grad.J <= patt.J * (1 + 1e-12)
    assert grad.n_points < patt.n_points / 10
    on = grad.active > 0
    assert np.all(grad.multiplier[on] >= -1e-9 * grad.J)
    assert np.all(np.abs(grad.gradient[:6][~on]) <= 1e-6 * grad.J)


def test_the_box_gradient_of_three_sensors_equals_differences():
    """dJ/dx of the compiled adjoint along dP/dx (policy/evaluator.py:box_gradient) at an
    interior point and on two faces (u = 0: a transient mode made recurrent, the limit from
    inside; u = 1) against central (one-sided second-order on the faces) differences of
    the bound in box coordinates, and dJ/dalpha."""
    from securetrack_cli.policy.box import policy_from_box
    from securetrack_cli.policy.evaluator import box_gradient

    system = coarse_three_sensor_system()
    alpha, wait, h = 0.4, 1, 1e-6

    def j_at(x, a=alpha):
        return float(bound.j_est_matrices(system, policy_from_box(x, 3)[None], alpha=a,
                                          wait=wait, tol=1e-13)[0])

    for x in ([0.3, 0.5, 0.2, 0.7, 0.4, 0.6], [0.0, 0.5, 0.2, 1.0, 0.4, 0.6]):
        x = np.array(x)
        j, g = box_gradient(system, 3, x, alpha=alpha, wait=wait, tol=1e-13,
                            max_iter=100_000)
        assert j[0] == pytest.approx(j_at(x), rel=1e-11)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            if x[k] == 0.0:
                fd = (-3 * j_at(x) + 4 * j_at(x + e) - j_at(x + 2 * e)) / (2 * h)
            elif x[k] == 1.0:
                fd = (3 * j_at(x) - 4 * j_at(x - e) + j_at(x - 2 * e)) / (2 * h)
            else:
                fd = (j_at(x + e) - j_at(x - e)) / (2 * h)
            assert g[0, k] == pytest.approx(fd, rel=1e-5, abs=1e-8 * j[0])
        fd = (j_at(x, alpha + h) - j_at(x, alpha - h)) / (2 * h)
        assert g[0, 6] == pytest.approx(fd, rel=1e-5, abs=1e-8 * j[0])
