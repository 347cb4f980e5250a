"""Benchmark: the optimizer (securetrack_cli.policy.search) vs plain references on the same slices.

Run:  python benchmarks/bench_optimize.py [--repeat R]

For (D, alpha) slices of the paper's Fig. 2 across every regime (the transition region
included), starting from the paper's 101 x 101 grid slice:

* production: ``search.optimize_slice`` (pattern search from the grid's local minima,
  snapping, parabolic polish, KKT certificate);
* reference 1: scipy's Nelder-Mead from the grid optimum on the box (clipped to it, +inf
  for divergent points), xatol 1e-9, fatol 1e-13;
* reference 2: a plain local grid of step 1e-4 (+-1e-2 around the grid optimum: 201 x 201
  points, one vectorised bound call).

Prints per slice: time, bound evaluations, J found relative to the best of the three, and
|p - p_ref|; the machine; the medians over ``--repeat`` runs (timings on a shared machine
are noisy: repeat).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    import securetrack_cli  # noqa: F401 - installed
except ImportError:  # run from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scipy.optimize import minimize  # noqa: E402

from securetrack_cli.bound.kernels import paper as kernel
from securetrack_cli.workflows import optimize as optimize_flow  # noqa: E402
from securetrack_cli.policy import search  # noqa: E402
from securetrack_cli.bound.solve import j_est_slice, j_est_points, grid_optimum  # noqa: E402
from securetrack_cli.scenario.load import default_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sweep import machine  # noqa: E402

SLICES = [(0, 0.2), (0, 0.38), (0, 0.42), (0, 0.8), (1, 0.54), (1, 0.56), (2, 0.622),
          (2, 0.7)]
GRID = np.round(np.linspace(0.0, 1.0, 101), 12)
TOL = 1e-12


def nelder_mead(problem, d, a, x0):
    count = [0]

    def f(x):
        count[0] += 1
        x = np.clip(x, 0.0, 1.0)
        j = j_est_points(problem, d, a, x[:1], x[1:], TOL)[0]
        return j if np.isfinite(j) else 1e300

    res = minimize(f, x0, method="Nelder-Mead",
                   options={"xatol": 1e-9, "fatol": 1e-13, "maxfev": 20000,
                            "initial_simplex": [x0, np.clip(x0 + [0.01, 0], 0, 1) if x0[0] < 1
                                                else x0 - [0.01, 0],
                                                np.clip(x0 + [0, 0.01], 0, 1) if x0[1] < 1
                                                else x0 - [0, 0.01]]})
    return np.clip(res.x, 0, 1), float(res.fun), count[0]


def local_grid(problem, d, a, x0):
    p = np.clip(x0[0] + 1e-4 * np.arange(-100, 101), 0, 1)
    q = np.clip(x0[1] + 1e-4 * np.arange(-100, 101), 0, 1)
    j = j_est_slice(problem, d, a, np.unique(p), np.unique(q), TOL)
    ps, qs, js = optimum(j, np.unique(p), np.unique(q), rtol=1e-14)
    return np.array([ps, qs]), js, j.size


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    kernel.warmup()
    scenario = default_scenario()
    problem = scenario.system()
    ev = optimize_flow.evaluator_for(scenario)
    print(f"machine: {machine()}")
    print(f"slices: {SLICES}; start grid 101 x 101; solver tol {TOL:g}; median of "
          f"{args.repeat} runs")
    grids = {s: j_est_slice(problem, s[0], s[1], GRID, GRID, scenario.tol) for s in SLICES}
    rows = []
    for d, a in SLICES:
        jg = grids[d, a]
        ps, qs, _ = optimum(jg, GRID, GRID)
        x0 = np.array([ps, qs])
        times = {"opt": [], "nm": [], "grid": []}
        for _ in range(args.repeat):
            t = time.perf_counter()
            res = search.optimize_slice(ev.at(d, a), 2, jg, GRID, GRID)
            times["opt"].append(time.perf_counter() - t)
            t = time.perf_counter()
            nm = nelder_mead(problem, d, a, x0)
            times["nm"].append(time.perf_counter() - t)
            t = time.perf_counter()
            lg = local_grid(problem, d, a, x0)
            times["grid"].append(time.perf_counter() - t)
        best = min(res.J, nm[1], lg[1])
        med = {k: float(np.median(v)) for k, v in times.items()}
        rows.append((d, a, res, nm, lg, best, med))
        print(f"D={d} alpha={a:.3f}  optimizer: {med['opt']:.3f} s {res.n_points:5d} evals "
              f"J/best-1 {res.J / best - 1:+.1e} p* {res.x[0]:.7f} q* {res.x[1]:.4f} | "
              f"Nelder-Mead: {med['nm']:.3f} s {nm[2]:5d} evals J/best-1 {nm[1] / best - 1:+.1e}"
              f" |dp| {abs(nm[0][0] - res.x[0]):.1e} | 1e-4 grid: {med['grid']:.3f} s "
              f"{lg[2]:5d} evals J/best-1 {lg[1] / best - 1:+.1e} |dp| "
              f"{abs(lg[0][0] - res.x[0]):.1e}")
    tot = {k: sum(r[6][k] for r in rows) for k in ("opt", "nm", "grid")}
    worst = {"opt": max(r[2].J / r[5] - 1 for r in rows),
             "nm": max(r[3][1] / r[5] - 1 for r in rows),
             "grid": max(r[4][1] / r[5] - 1 for r in rows)}
    print(f"total: optimizer {tot['opt']:.2f} s (worst J/best-1 {worst['opt']:.1e}), "
          f"Nelder-Mead {tot['nm']:.2f} s ({worst['nm']:.1e}), 1e-4 local grid "
          f"{tot['grid']:.2f} s ({worst['grid']:.1e}); ratios: Nelder-Mead / optimizer "
          f"{tot['nm'] / tot['opt']:.2f}, grid / optimizer {tot['grid'] / tot['opt']:.2f}")


if __name__ == "__main__":
    main()
