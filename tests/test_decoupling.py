"""Decoupling (bound.decouple): the x-pitch and y-roll blocks of the quadrotor are merged
as one block of multiplicity 2 only when they are equal up to signs. Here they differ only
in their noise, so they must not be merged: J must equal the plain reference on the full
12-state problem (securetrack_cli.reference: all modes, no decoupling, no merging)."""
from __future__ import annotations

import numpy as np
import pytest

from securetrack_cli.bound.decouple import decouple
from securetrack_cli.bound.solve import j_est_points
from securetrack_cli.model.system import EstimationProblem
from securetrack_cli.model.quadrotor import STATE_NAMES
from securetrack_cli.bound.reference import j_est_reference

PAPER = EstimationProblem.paper()


def j_est(p, q, alpha, wait, system=None):
    """J_est(p, q) at one point (the paper's system by default)."""
    system = PAPER if system is None else system
    return float(j_est_points(system, wait, alpha, np.array([p]), np.array([q]))[0])
Y_STATES = [STATE_NAMES.index(s) for s in ("y", "vy", "roll", "roll_rate")]


def _with(w=None, v_gps=None, v_camera=None) -> EstimationProblem:
    return EstimationProblem(PAPER.a, PAPER.w if w is None else w, PAPER.c,
                             PAPER.v_gps if v_gps is None else v_gps,
                             PAPER.v_camera if v_camera is None else v_camera)


def _scaled(m: np.ndarray, index: int, factor: float) -> np.ndarray:
    m = m.copy()
    m[index, index] *= factor
    return m


CASES = {
    "process noise on y": _with(w=_scaled(PAPER.w, Y_STATES[0], 3.0)),
    "GPS noise on roll": _with(v_gps=_scaled(PAPER.v_gps, Y_STATES[2], 2.0)),
    "camera noise on vy": _with(v_camera=_scaled(PAPER.v_camera, Y_STATES[1], 0.5)),
}
POINTS = [(0.3, 0.6, 0.2, 0), (0.7, 0.4, 0.5, 1), (0.05, 0.9, 0.4, 2)]


def test_the_paper_problem_merges_x_and_y():
    mult = sorted(b.multiplicity for b in decouple(PAPER))
    assert mult == [1, 1, 2], mult  # z, yaw, and x-pitch = y-roll (up to signs)


@pytest.mark.parametrize("case", list(CASES))
def test_blocks_that_differ_only_in_noise_are_not_merged(case):
    prob = CASES[case]
    assert sorted(b.multiplicity for b in decouple(prob)) == [1, 1, 1, 1], case
    assert sorted(len(b.states) for b in decouple(prob)) == [2, 2, 4, 4]


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("p,q,alpha,wait", POINTS)
def test_unmerged_blocks_equal_the_full_reference(case, p, q, alpha, wait):
    prob = CASES[case]
    fast = j_est(p, q, alpha, wait, prob)
    ref = j_est_reference(prob, p, q, alpha, wait, tol=1e-12)
    assert fast == pytest.approx(ref, rel=1e-7)
    # and the noise change matters: a wrong merge (x counted twice) would be this far off
    merged_wrongly = j_est(p, q, alpha, wait, PAPER)
    assert abs(fast - merged_wrongly) > 1e-3 * ref
