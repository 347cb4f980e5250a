"""Benchmark: the exact sensitivities of the bound and what they cost `optimize` on Fig. 2.

Run:  python benchmarks/bench_gradient.py [--repeat N] [--skip-command]

* per point, on optima of every regime of the paper's Fig. 2: J from the compiled kernel
  at tolerance 1e-12 (what the pattern search evaluates) against ``st.gradient`` (J and
  dJ/dp, dJ/dq, dJ/dalpha by the adjoint solve), and the central differences of the kernel
  that the same three derivatives would take (6 evaluations), median of ``--repeat``;
* the whole command ``securetrack optimize configs/paper-fig2.yaml -j 2 --no-cache``, with
  ``--boundaries bisection`` (the default: pattern search per slice, bisection of the
  boundaries), ``--boundaries bisection --gradient`` (plus the exact derivatives at every
  optimum) and ``--boundaries exact`` (the same slices, boundaries from the derivative
  conditions, derivatives at every optimum), in the same run, wall and CPU time, and the
  largest |J*| difference and boundary differences between the bisection and exact files.

Wall times on a shared machine depend on the load; CPU times (user + system) much less,
so both are printed, with the load average.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: (p, q, alpha, D): optima of the all-GPS, mixed, periodic and all-camera regimes.
POINTS = [(0.0, 1.0, 0.30, 0), (0.004, 1.0, 0.38, 0), (1.0, 1.0, 0.42, 0),
          (1.0, 0.0, 0.50, 1), (0.148, 1.0, 0.625, 2)]


def load() -> str:
    return "load average %.1f %.1f %.1f" % os.getloadavg()


def per_point(repeat: int) -> None:
    import securetrack_cli as st
    from securetrack_cli.bound.solve import j_est_points

    system = st.load_scenario(None).system()
    st.gradient(0.3, 0.6, alpha=0.3, wait=0)  # compile / load the kernel, import scipy
    print(f"{'point (p, q, alpha, D)':>28} {'J kernel':>10} {'gradient':>10} "
          f"{'6 differences':>14}")
    for p, q, a, d in POINTS:
        def kernel():
            j_est_points(system, d, a, np.array([p]), np.array([q]), 1e-12)

        def grad():
            st.gradient(p, q, alpha=a, wait=d)

        def diffs():
            j_est_points(system, d, a, np.array([p] * 4), np.array([q] * 4), 1e-12)
            j_est_points(system, d, a, np.array([p, p]), np.array([q, q]), 1e-12)

        times = []
        for f in (kernel, grad, diffs):
            runs = []
            for _ in range(repeat):
                t = time.perf_counter()
                f()
                runs.append(time.perf_counter() - t)
            times.append(statistics.median(runs))
        print(f"{str((p, q, a, d)):>28} {times[0] * 1e3:>8.2f}ms {times[1] * 1e3:>8.2f}ms "
              f"{times[2] * 1e3:>12.2f}ms")


def command(method: str, out: Path, extra: tuple = ()) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "securetrack_cli", "optimize",
                          "configs/paper-fig2.yaml", "-j", "2", "--no-cache", "-q",
                          "--boundaries", method, *extra, "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        sys.exit(f"optimize --boundaries {method} failed:\n{res.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-command", action="store_true",
                    help="only the per-point costs")
    args = ap.parse_args()
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, python "
          f"{platform.python_version()}; {load()}")
    per_point(args.repeat)
    if args.skip_command:
        return
    import securetrack_cli as st

    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for label, method, extra in (("bisection", "bisection", ()),
                                     ("bisection --gradient", "bisection", ("--gradient",)),
                                     ("exact", "exact", ())):
            files[label] = Path(tmp) / f"{label.replace(' ', '')}.h5"
            wall, cpu = command(method, files[label], extra)
            print(f"optimize --boundaries {label:<20}: wall {wall:7.1f} s, CPU {cpu:7.1f} s "
                  f"({load()})")
        a, b = (st.read_optimize(files[m]) for m in ("bisection", "exact"))
        print(f"max |J*_bisection - J*_exact| = {np.nanmax(np.abs(a.J_star - b.J_star)):.3g}")
        for r in range(len(a.boundaries["alpha"])):
            lo, hi = a.boundaries["alpha_lo"][r], a.boundaries["alpha_hi"][r]
            root = b.boundaries["alpha"][r]
            print(f"  D = {a.boundaries['wait'][r]}: bisection [{lo:.9f}, {hi:.9f}], "
                  f"{b.boundaries['method'][r]} {root:.10f} "
                  f"({'inside' if lo <= root <= hi else f'{min(abs(root - lo), abs(root - hi)):.1e} outside'})")


if __name__ == "__main__":
    main()
