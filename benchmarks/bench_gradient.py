"""Benchmark: the exact sensitivities of the bound and what they buy `optimize` on Fig. 2.

Run:  python benchmarks/bench_gradient.py [--repeat N] [--runs R] [--skip-command]

* per point, on optima of every regime of the paper's Fig. 2: J from the compiled kernel
  at tolerance 1e-12 (what a search evaluates), the compiled adjoint (J and dJ/dp, dJ/dq,
  dJ/dalpha), the adjoint in numpy on the unfolded chain (the plain reference), and the
  central differences of the kernel the same three derivatives would take (6
  evaluations); median of ``--repeat``;
* the whole command ``securetrack optimize configs/paper-fig2.yaml -j 2 --no-cache``
  (``--jobs`` sets -j)
  (imports, kernel loading, writing the file), ``--runs`` times each, alternating:
  ``--search pattern --boundaries bisection`` (the pattern search from a 21 x 21 grid and
  bisection of the boundaries: the reference), and the default (``--search gradient
  --boundaries exact`` here: descent on the exact gradient from an 11 x 11 grid, exact
  boundaries, the derivatives at every optimum); median wall and CPU time and their
  ratio, the largest relative J* difference, and each exact boundary against the
  bisection's bracket.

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
    from securetrack_cli.bound.gradient import gradient_points
    from securetrack_cli.bound.solve import j_est_points

    system = st.load_scenario(None).system()
    st.gradient(0.3, 0.6, alpha=0.3, wait=0)  # compile / load the kernel, import scipy
    print(f"{'point (p, q, alpha, D)':>28} {'J kernel':>10} {'adjoint':>10} "
          f"{'numpy adjoint':>14} {'6 differences':>14}")
    for p, q, a, d in POINTS:
        def kernel():
            j_est_points(system, d, a, np.array([p]), np.array([q]), 1e-12)

        def grad():
            st.gradient(p, q, alpha=a, wait=d)

        def plain():
            gradient_points(system, p, q, alpha=a, wait=d, compiled=False)

        def diffs():
            j_est_points(system, d, a, np.array([p] * 4), np.array([q] * 4), 1e-12)
            j_est_points(system, d, a, np.array([p, p]), np.array([q, q]), 1e-12)

        times = []
        for f in (kernel, grad, plain, diffs):
            runs = []
            for _ in range(repeat):
                t = time.perf_counter()
                f()
                runs.append(time.perf_counter() - t)
            times.append(statistics.median(runs))
        print(f"{str((p, q, a, d)):>28} {times[0] * 1e3:>8.2f}ms {times[1] * 1e3:>8.2f}ms "
              f"{times[2] * 1e3:>12.2f}ms {times[3] * 1e3:>12.2f}ms")


def command(out: Path, extra: tuple = (), jobs: int = 2) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "securetrack_cli", "optimize",
                          "configs/paper-fig2.yaml", "-j", str(jobs), "--no-cache", "-q",
                          *extra, "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        sys.exit(f"optimize {' '.join(extra)} failed:\n{res.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


VARIANTS = (("pattern + bisection", ("--search", "pattern", "--boundaries", "bisection")),
            ("default (gradient + exact)", ()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--runs", type=int, default=3, help="runs of each command")
    ap.add_argument("--jobs", type=int, default=2, help="optimize -j")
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
        times = {label: [] for label, _ in VARIANTS}
        files = {label: Path(tmp) / f"{k}.h5" for k, (label, _) in enumerate(VARIANTS)}
        for _ in range(args.runs):
            for label, extra in VARIANTS:
                times[label].append(command(files[label], extra, args.jobs))
        for label, _ in VARIANTS:
            wall = statistics.median(t[0] for t in times[label])
            cpu = statistics.median(t[1] for t in times[label])
            print(f"optimize -j {args.jobs} {label:<28}: median wall {wall:6.1f} s, CPU "
                  f"{cpu:6.1f} s ({args.runs} runs)")
        (ref, _), (new, _) = VARIANTS
        ratio_wall = statistics.median(t[0] for t in times[ref]) / \
            statistics.median(t[0] for t in times[new])
        ratio_cpu = statistics.median(t[1] for t in times[ref]) / \
            statistics.median(t[1] for t in times[new])
        print(f"speed-up of the default: wall {ratio_wall:.2f}x, CPU {ratio_cpu:.2f}x ({load()})")
        a, b = (st.read_optimize(files[label]) for label, _ in VARIANTS)
        rel = np.nanmax(np.abs(b.J_star / a.J_star - 1))
        print(f"max |J*_default / J*_pattern - 1| = {rel:.2g}; regimes equal: "
              f"{np.array_equal(a.regime, b.regime)}; search {b.attrs['search']}, "
              f"boundaries {b.attrs['boundaries']}")
        for r in range(len(a.boundaries["alpha"])):
            lo, hi = a.boundaries["alpha_lo"][r], a.boundaries["alpha_hi"][r]
            root = b.boundaries["alpha"][r]
            where = ("inside" if lo <= root <= hi else
                     f"{min(abs(root - lo), abs(root - hi)):.1e} outside")
            print(f"  D = {a.boundaries['wait'][r]}: bisection [{lo:.9f}, {hi:.9f}], "
                  f"{b.boundaries['method'][r]} {root:.10f} ({where})")


if __name__ == "__main__":
    main()
