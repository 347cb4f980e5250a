"""Benchmark: production bound solver vs the plain reference (value iteration of eq. 22).

Run:  python benchmarks/bench_sweep.py [--points N] [--slices K] [--full]

Times the plain reference (``securetrack_cli.bound.reference``: value iteration over all m modes
on the full 12 x 12 model, one point at a time) and the production solver on the same
points (random ones plus hard ones: alpha near 1 with small p, the transition region,
p or q at 0 or 1), then the production solver on whole 101 x 101 (D, alpha) slices, and
prints per-point times, the ratio, the max relative difference, the +inf pattern, the
machine, and the projected wall time of the paper's Fig. 2 sweep (3 x 101 slices).
``--full`` also runs ``securetrack sweep configs/paper-fig2.yaml --jobs 2 --no-cache``.
Slices are timed in wall and CPU time: on a shared machine the wall time grows with the
load. ``benchmarks/bench_cli.py`` times the first run after an install (compile), the
real sweep and the cached re-run.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

try:
    import securetrack_cli  # noqa: F401 - installed
except ImportError:  # run from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from securetrack_cli.bound.kernels import paper as kernel  # noqa: E402
from securetrack_cli.bound.solve import j_est_slice, j_est_points  # noqa: E402
from securetrack_cli.model.system import EstimationProblem  # noqa: E402
from securetrack_cli.bound.reference import j_est_reference  # noqa: E402


def machine() -> str:
    blas = "unknown"
    try:
        cfg = np.show_config(mode="dicts")
        info = cfg.get("Build Dependencies", {}).get("blas", {})
        blas = f"{info.get('name', '?')} {info.get('version', '')}".strip()
    except Exception:  # noqa: BLE001 - informational only
        pass
    import numba

    return (f"{platform.platform()}, {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores, python {platform.python_version()}, numpy {np.__version__}"
            f", BLAS {blas}, numba {numba.__version__}")


def sample_points(n_random: int, seed: int = 0) -> list[tuple[float, float, float, int]]:
    rng = np.random.default_rng(seed)
    pts = [(round(float(p), 2), round(float(q), 2), round(float(a), 2), int(d))
           for p, q, a, d in zip(rng.random(n_random), rng.random(n_random),
                                 rng.random(n_random), rng.integers(0, 3, n_random))]
    hard = [(0.01, 0.5, 0.99, 0), (0.01, 0.99, 1.0, 2), (0.02, 0.3, 0.97, 1),
            (0.0, 1.0, 1.0, 0), (0.0, 0.5, 0.4, 1), (1.0, 0.0, 0.6, 2), (1.0, 1.0, 0.45, 0),
            (0.5, 0.0, 0.3, 1), (0.0, 0.01, 0.9, 2), (1.0, 0.01, 0.5, 0),
            (0.3, 1.0, 0.45, 0), (0.9, 0.95, 0.55, 1), (0.1, 0.9, 0.62, 2), (0.6, 0.6, 0.5, 0)]
    return [pt for pt in pts + hard if pt[0] + pt[1] > 0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=40, help="random points (plus 14 hard ones)")
    ap.add_argument("--slices", type=int, default=6, help="whole 101 x 101 slices to time")
    ap.add_argument("--full", action="store_true", help="also time the real Fig. 2 sweep")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    prob = EstimationProblem.paper()
    t = time.perf_counter()
    kernel.warmup()
    j_est_points(prob, 0, 0.5, np.array([0.5]), np.array([0.5]))
    print(f"kernel load/compile: {time.perf_counter() - t:.2f} s (compiled once per install)")

    pts = sample_points(args.points)
    ref_t, fast_t, rel, inf_mismatch = [], [], [], 0
    for p, q, a, d in pts:
        t = time.perf_counter()
        r = j_est_reference(prob, p, q, a, d, tol=1e-11)
        ref_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        f = float(j_est_points(prob, d, a, np.array([p]), np.array([q]))[0])
        fast_t.append(time.perf_counter() - t)
        if np.isinf(r) or np.isinf(f):
            inf_mismatch += int(np.isinf(r) != np.isinf(f))
        else:
            rel.append(abs(f - r) / abs(r))
    worst = int(np.argmax(rel))
    print(f"\n[{len(pts)} points: {args.points} random + hard ones; reference tol 1e-11, "
          f"production tol 1e-9]")
    print(f"  plain reference : {1e3 * np.mean(ref_t):9.3f} ms/point (median "
          f"{1e3 * np.median(ref_t):.3f}, max {1e3 * np.max(ref_t):.1f})")
    print(f"  production (1 point per call, incl. call overhead): {1e3 * np.mean(fast_t):.3f} ms/point")
    print(f"  max relative difference: {max(rel):.2e} (at p, q, alpha, D = {pts[worst]}); "
          f"+inf pattern mismatches: {inf_mismatch}")

    g = np.round(np.arange(101) * 0.01, 10)
    combos = [(0, 0.0), (0, 0.45), (1, 0.3), (1, 0.56), (2, 0.63), (2, 1.0), (0, 0.9),
              (1, 1.0), (2, 0.2)][:args.slices]
    slice_t, slice_cpu = [], []
    for d, a in combos:
        t, c = time.perf_counter(), time.process_time()
        j = j_est_slice(prob, d, a, g, g)
        slice_t.append(time.perf_counter() - t)
        slice_cpu.append(time.process_time() - c)
        print(f"  slice D={d} alpha={a:.2f}: {slice_t[-1]:.3f} s wall, {slice_cpu[-1]:.3f} s CPU "
              f"({1e6 * slice_cpu[-1] / j.size:.1f} us/point CPU, {int(np.isinf(j).sum())} +inf)")
    print(f"  load average during the slices: {os.getloadavg()[0]:.1f} (2 cores shared: wall "
          "times grow with it, CPU times much less)")
    per_point = np.mean(slice_t) / g.size ** 2
    per_point_cpu = np.mean(slice_cpu) / g.size ** 2
    ratio = np.mean(ref_t) / per_point
    print(f"\n  production in slices: {1e6 * per_point:.1f} us/point wall, "
          f"{1e6 * per_point_cpu:.1f} us/point CPU -> {ratio:.0f}x faster than "
          f"the plain reference's mean, {np.median(ref_t) / per_point:.0f}x its median (wall)")
    n_slices = 3 * 101
    cores = min(2, os.cpu_count() or 1)
    print(f"  projected Fig. 2 sweep (3 x 101 slices of 101 x 101): "
          f"{n_slices * np.mean(slice_t):.0f} s on one core, "
          f"{n_slices * np.mean(slice_t) / cores:.0f} s with --jobs {cores} "
          f"(from CPU time: {n_slices * np.mean(slice_cpu) / cores:.0f} s); "
          f"plain reference: {n_slices * g.size ** 2 * np.mean(ref_t) / 3600:.1f} h on one core")
    bursty_vs_paper(prob, g, combos)
    if args.full:
        root = Path(__file__).resolve().parents[1]
        cmd = [sys.executable, "-m", "securetrack_cli", "sweep", str(root / "configs/paper-fig2.yaml"),
               "--jobs", "2", "--no-cache", "-q", "-o", "/tmp/bench-fig2.h5"]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        print(f"  real sweep --jobs 2 --no-cache: {time.perf_counter() - t:.1f} s wall")


def bursty_vs_paper(prob, g, combos, repeats: int = 3) -> None:
    """Issue 11's floor: a bursty general scenario (the paper's physics, a jammer of memory
    c = 0.5, solved by the general kernel) against the paper's scenario on the same slices,
    in this run; CPU time per point and the ratio. Each slice is timed ``repeats`` times,
    paper and bursty alternating, and the fastest of each kept (on a shared machine the
    slowest runs measure the neighbours)."""
    from securetrack_cli.bound import general as mjls
    from securetrack_cli.model.system import Attack, System

    base = System.paper(prob.a, prob.w, prob.c, prob.v_gps, prob.v_camera)
    bursty = System(base.a, base.w, base.sensors, Attack("bursty", 0.5))
    t = time.perf_counter()
    mjls.warmup()
    print(f"\n[bursty jammer c = 0.5 on the paper's physics: general kernel "
          f"(load/compile {time.perf_counter() - t:.2f} s)]")
    ratios = []
    for d, a in combos:
        cpu = [np.inf, np.inf]
        for _ in range(repeats):
            for k, system in enumerate((prob, bursty)):
                c = time.process_time()
                j_est_slice(system, d, a, g, g)
                cpu[k] = min(cpu[k], time.process_time() - c)
        ratios.append(cpu[1] / cpu[0])
        print(f"  slice D={d} alpha={a:.2f}: paper {1e6 * cpu[0] / g.size ** 2:.1f} us/point, "
              f"bursty {1e6 * cpu[1] / g.size ** 2:.1f} us/point CPU -> {ratios[-1]:.2f}x")
    print(f"  bursty / paper per point: {np.mean(ratios):.2f}x mean, {np.min(ratios):.2f}-"
          f"{np.max(ratios):.2f}x over {len(ratios)} slices (fastest of {repeats} runs each; "
          "issue 11's floor: at most 3x)")


if __name__ == "__main__":
    main()
