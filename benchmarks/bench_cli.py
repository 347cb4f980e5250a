"""Benchmark: what a user waits for around the solver (first run, sweep, cached re-run).

Run:  python benchmarks/bench_cli.py [--repeat N] [--skip-sweep]

* first run after an install: numba compiling the kernel, timed in a subprocess with an
  empty NUMBA_CACHE_DIR (exactly what a fresh install does: numba finds no cache), then
  the load from that cache; also whether the one-line notice is printed exactly when the
  cache is missing (``bound.kernels.compile.is_compiled``);
* the paper's Fig. 2 sweep, ``securetrack sweep --jobs 2`` with an empty cache directory
  (every slice computed, the cache filled as a side effect);
* the same command again, every slice from the cache: wall and CPU time (median of
  ``--repeat``), and the modules it imports (it must not import scipy, numba, matplotlib
  or joblib).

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

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy", "numba", "matplotlib", "joblib")


def run(cmd: list[str], env: dict | None = None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child and its children, result)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, env={**os.environ, **(env or {})}, capture_output=True, text=True,
                         cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if res.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{res.stderr}")
    return wall, cpu, res


def load() -> str:
    return "load average %.1f %.1f %.1f" % os.getloadavg()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="cached re-runs to time")
    ap.add_argument("--skip-sweep", action="store_true",
                    help="skip the full sweep (and so the cached re-run)")
    args = ap.parse_args()
    py = sys.executable
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, python "
          f"{platform.python_version()}; {load()}")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = {"NUMBA_CACHE_DIR": str(tmp / "numba")}
        probe = ("from securetrack_cli.bound.kernels import compile as jit; "
                 "c = jit.is_compiled(jit.PAPER); jit.ensure_compiled(jit.PAPER); "
                 "print(c, jit.is_compiled(jit.PAPER))")
        wall, cpu, res = run([py, "-c", probe], env)
        before, after = res.stdout.split()
        print(f"\nfirst run after an install (kernel compile, empty numba cache): {wall:.1f} s wall, "
              f"{cpu:.1f} s CPU; is_compiled before/after: {before}/{after} (want False/True)")
        wall, cpu, res = run([py, "-c", probe], env)
        print(f"next run (load from numba's cache): {wall:.2f} s wall, {cpu:.2f} s CPU; "
              f"is_compiled: {res.stdout.split()[0]} (want True)")

        if args.skip_sweep:
            return
        cache = {"SECURETRACK_CACHE_DIR": str(tmp / "slices")}
        out = str(tmp / "fig2.h5")
        sweep = [py, "-m", "securetrack_cli", "sweep", "--jobs", "2", "-q", "-o", out]
        print(f"\n[paper Fig. 2: 3 x 101 slices of 101 x 101; {load()}]")
        wall, cpu, _ = run(sweep, cache)
        print(f"  sweep --jobs 2, nothing cached: {wall:.1f} s wall, {cpu:.1f} s CPU in all "
              f"processes (/ 2 cores = {cpu / 2:.1f} s: the wall time on an idle machine); "
              f"{load()}")
        walls, cpus = [], []
        for _ in range(args.repeat):
            wall, cpu, res = run([py, "-m", "securetrack_cli", "sweep", "-o", out], cache)
            walls.append(wall)
            cpus.append(cpu)
        print(f"  same sweep again, all from the cache (with the optima table, as a user runs "
              f"it): median {statistics.median(walls):.2f} s wall (min {min(walls):.2f}), "
              f"{statistics.median(cpus):.2f} s CPU; {load()}")
        _, _, res = run([py, "-X", "importtime", "-m", "securetrack_cli", "sweep", "-q", "-o", out],
                        cache)
        mods = {line.split("|")[-1].strip().split(".")[0] for line in res.stderr.splitlines()
                if line.startswith("import time:")}
        heavy = [m for m in HEAVY if m in mods]
        total = sum(int(line.split("|")[0].split(":")[1]) for line in res.stderr.splitlines()
                    if line.startswith("import time:") and line.split("|")[0].split(":")[1].strip().isdigit())
        print(f"  cached run imports {len(mods)} top-level packages in {total / 1e6:.2f} s "
              f"(self times); heavy ones imported: {heavy or 'none'}")


if __name__ == "__main__":
    main()
