"""Numerical edge cases through `sweep` on tiny grids, checked against the plain reference
solver (securetrack_cli.reference) at a few points, or a clear config error."""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import scipy.linalg

from faultkit import assert_one_line_error, run, write
from securetrack_cli.scenario.load import load_config
from securetrack_cli.bound.reference import j_est_reference

HALF = "grid:\n  p: [0.0, 0.5, 1.0]\n  q: [0.0, 0.5, 1.0]\n"
ONES11 = "[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, "
CASES = {
    "alpha-0-and-1": ("wait: [0]\nalpha: [0.0, 1.0]\n" + HALF,
                      [(0, 0, 1.0, 0.5), (0, 1, 0.5, 1.0), (0, 1, 0.0, 1.0), (0, 0, 0.5, 0.5)]),
    "one-point-grid": ("wait: [0]\nalpha: [0.5]\ngrid: {p: [0.5], q: [0.5]}\n",
                       [(0, 0, 0.5, 0.5)]),
    "D-20": ("wait: [20]\nalpha: [0.3]\ngrid: {p: [0.5, 1.0], q: [0.5, 1.0]}\n",
             [(0, 0, 0.5, 0.5), (0, 0, 1.0, 1.0)]),
    "W-1e4": ("wait: [0]\nalpha: [0.0, 0.5]\nnoise: {process: 10000.0}\n" + HALF,
              [(0, 1, 0.5, 0.5), (0, 0, 1.0, 0.5)]),
    "gps-eigenvalue-1e-11": (f"wait: [0]\nalpha: [0.5]\nnoise: {{gps: {ONES11}1.0e-11]}}\n"
                             + HALF, [(0, 0, 0.5, 0.5), (0, 0, 1.0, 1.0)]),
    # value iteration from 0 (the reference) crawls in the yaw-rate mode with process noise
    # 1e-11 (gain ~ sqrt(1e-11)) and its stopping rule stops 1.7e-7 (relative) short; the
    # tool (Newton, certified) agrees with the DARE to 1e-9 at p = 0, q = 1, alpha = 0 instead
    "W-eigenvalue-1e-11": (f"wait: [0]\nalpha: [0.0, 0.5]\n"
                           f"noise: {{process: {ONES11}1.0e-11]}}\n" + HALF,
                           [(0, 1, 0.5, 0.5), (0, 1, 0.5, 1.0)], 1e-6),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_edge_case_matches_reference(capsys, case):
    text, points, *rel = CASES[case]
    rel = rel[0] if rel else 1e-7
    cfg = write("edge.yaml", "name: edge\n" + text)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache")
    assert rc == 0, err
    scenario = load_config(cfg)
    problem = scenario.system()
    with h5py.File("results/edge.h5", "r") as f:
        g = f["sweep"]
        J, p, q, alpha, wait = (g[n][()] for n in ("J", "p", "q", "alpha", "wait"))
        j_star = g["J_star"][()]
    assert J.shape == (len(wait), len(alpha), len(p), len(q))
    for i, k, pv, qv in points:
        ip, iq = int(np.flatnonzero(p == pv)[0]), int(np.flatnonzero(q == qv)[0])
        want = j_est_reference(problem, pv, qv, float(alpha[k]), int(wait[i]))
        got = J[i, k, ip, iq]
        if math.isinf(want):
            assert math.isinf(got), (case, pv, qv, got)
        else:
            assert got == pytest.approx(want, rel=rel), (case, pv, qv)
    if 0.0 in alpha and 0.0 in p and 1.0 in q:  # all GPS, no attack: the Kalman DARE
        k, iq = int(np.flatnonzero(alpha == 0.0)[0]), int(np.flatnonzero(q == 1.0)[0])
        a, w, c, v_gps, _ = problem.paper_matrices()
        dare = np.trace(scipy.linalg.solve_discrete_are(a.T, c.T, w, v_gps))
        assert J[0, k, 0, iq] == pytest.approx(dare, rel=1e-9), case
    finite = np.isfinite(J)
    for i in range(len(wait)):
        for k in range(len(alpha)):
            s = J[i, k][finite[i, k]]
            if s.size:  # the optimum, up to the documented 1e-7 tie rule of eq. (24)
                assert j_star[i, k] in s and j_star[i, k] <= s.min() * (1 + 1e-7)
            else:
                assert np.isinf(j_star[i, k])
    rc, out, err = run(capsys, "show", "results/edge.h5", "--check")
    assert rc == 0, err


@pytest.mark.parametrize("key", ["gps", "process", "camera"])
def test_eigenvalue_1e_12_is_a_clear_config_error(capsys, key):
    cfg = write("edge.yaml", f"name: edge\nwait: [0]\nalpha: [0.5]\n{HALF}"
                             f"noise: {{{key}: {ONES11}1.0e-12]}}\n")
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache")
    assert_one_line_error(rc, out, err, "edge.yaml", f"noise.{key}", "positive definite")
