"""What the libhdf5-crash guard of `show` and `plot` costs (store.probe_readable).

Before reading a result file, `show`, `plot` and `simulate --sweep` read all of it once in
a forked child, so that damaged metadata that makes libhdf5 segfault becomes a one-line
error. This measures that child against the read the command does anyway (read_sweep:
every dataset, sha256-checked) on a Fig. 2-sized file (3 x 101 x 101 x 101 J, random
values, written by the production writer), and the whole `securetrack show` command with
and without the guard. Medians of REPEAT runs; the machine is shared, so figures are noisy.
Run from the repository root:  python benchmarks/bench_probe.py
"""
from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from securetrack_cli.data.provenance import result_info  # noqa: E402
from securetrack_cli.data.sweep import SweepData  # noqa: E402
from securetrack_cli.store import common as store  # noqa: E402
from securetrack_cli.store.files import read_sweep, save  # noqa: E402

REPEAT = 7


def median_time(fn) -> float:
    times = []
    for _ in range(REPEAT):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def fig2_file(path: Path) -> None:
    from securetrack_cli.scenario.load import default_scenario

    scenario = default_scenario()
    rng = np.random.default_rng(0)
    wait, alpha = np.asarray(scenario.wait), np.asarray(scenario.alpha)
    p, q = np.asarray(scenario.p), np.asarray(scenario.q)
    j = 20 + 40 * rng.random((len(wait), len(alpha), len(p), len(q)))
    star = np.zeros((len(wait), len(alpha)))
    save(SweepData(result_info(scenario, "sweep"), alpha, wait, p, q, j, star, star,
                   star + 20, scenario.tol, scenario.max_iter), path)


def main() -> None:
    print(f"machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fig2.h5"
        fig2_file(path)
        print(f"file: {path.stat().st_size / 1e6:.1f} MB (J 3 x 101 x 101 x 101)")
        probe = median_time(lambda: store.probe_readable(path))
        read = median_time(lambda: read_sweep(path))
        print(f"probe_readable (forked child reads all): {probe * 1e3:8.1f} ms (median of {REPEAT})")
        print(f"read_sweep (what show reads anyway):     {read * 1e3:8.1f} ms")
        print(f"ratio probe / read: {probe / read:.2f}")
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        cmd = [sys.executable, "-m", "securetrack_cli", "show", str(path)]
        without = [sys.executable, "-c",
                   "import sys, securetrack_cli.store.common as s; s.probe_readable = lambda p: None; "
                   "from securetrack_cli.cli import main; sys.exit(main(sys.argv[1:]))",
                   "show", str(path)]
        run = lambda c: subprocess.run(c, env=env, check=True, capture_output=True)  # noqa: E731
        with_guard = median_time(lambda: run(cmd))
        no_guard = median_time(lambda: run(without))
        print(f"securetrack show, whole command: {with_guard:.3f} s with the guard, "
              f"{no_guard:.3f} s without (+{(with_guard - no_guard) * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()
