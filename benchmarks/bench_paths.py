"""Benchmark: every path off the compiled default, against the default at the same size.

Run:  python benchmarks/bench_paths.py [--runs N] [--only WORDS] [--list] [--jobs J]

Each row times two whole commands (imports, kernel loading, the work, writing the file)
in one run of this script: the command off the default path (A) and its reference on the
compiled default path at the same size (B), ``--runs`` times each, alternating A B A B,
each uncached (``--no-cache``, or a fresh cache directory for ``simulate``) into a
temporary directory. It prints per row the median wall time and CPU time (user + system
of the command and every process it waited for) of each, their ratios, and the floor the
ratio should meet (1.5, the EKF flight 2); the machine (CPU, cores, Python, numpy, numba)
and the load average before and after every row are printed too, since wall times on a
shared machine follow its load. ``--only`` keeps the rows whose label contains one of
the words (e.g. ``--only robust,ekf``); ``--list`` prints the rows and their commands.

The reference scenarios are written next to the runs: the paper's physics on the grids
of ``realistic.yaml`` (D = 0, 2, 5, alpha, p and q in steps of 0.05: 63 slices) and of
``fixed-wing.yaml`` (D = 0, 2: 42 slices), the default scenario with a chi2 detector on
the GPS and no spoof, the same with a ramp spoof and ``on_alarm: switch``, and a 4-state
boat of one's own (D = 2) for ``simulate --policy robust``.

Kernels are compiled (or loaded) once before the first row, so no row pays a compile.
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
CONFIGS = ROOT / "configs"

#: The paper's physics (the default scenario's keys) on other grids.
PAPER_GRID = """\
name: {name}
wait: {wait}
alpha: {{start: 0.0, stop: 1.0, step: 0.05}}
grid:
  p: {{start: 0.0, stop: 1.0, step: 0.05}}
  q: {{start: 0.0, stop: 1.0, step: 0.05}}
"""
DETECTOR = """\
name: detector-only
simulation:
  detector: {type: chi2, sensors: [gps], false_alarm: 0.01, on_alarm: none}
"""
RAMP_SWITCH = """\
name: gps-ramp
simulation:
  spoof: {sensor: gps, kind: ramp, states: [x], start: 20.0, rate: [0.5]}
  detector: {type: chi2, sensors: [gps], false_alarm: 0.01, on_alarm: switch, hold: 5.0}
"""
BOAT = """\
name: boat
plant:
  time: continuous            # position' = velocity, velocity' = -drag velocity + u
  sample_time: 0.1
  states: [north, east, v_north, v_east]
  units: [m, m, m/s, m/s]
  A: [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -0.2, 0], [0, 0, 0, -0.2]]
  B: [[0, 0], [0, 0], [1, 0], [0, 1]]
sensors:
  - name: gps
    measured: [north, east]
    noise: [4.0, 4.0]
    jam: loss
  - name: camera
    measured: [north, east]
    noise: 9.0
noise:
  process: [1.0e-4, 1.0e-4, 1.0e-2, 1.0e-2]
  initial: [1.0, 1.0, 0.01, 0.01]
wait: [2]
alpha: {start: 0.0, stop: 1.0, step: 0.05}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.05}
  q: {start: 0.0, stop: 1.0, step: 0.05}
simulation:
  reference: {states: [north, east], center: [0.0, 0.0], radius: 30.0, period: 120.0}
  initial: reference
  duration: 60.0
  runs: 100
  alpha: 0.3
  wait: 2
  robust: [0.2, 0.8]
"""


def scenarios(where: Path) -> dict[str, Path]:
    """Write the reference scenarios into ``where``: name -> path."""
    texts = {"paper63": PAPER_GRID.format(name="paper63", wait="[0, 2, 5]"),
             "paper42": PAPER_GRID.format(name="paper42", wait="[0, 2]"),
             "detector": DETECTOR, "ramp": RAMP_SWITCH, "boat": BOAT}
    out = {}
    for name, text in texts.items():
        out[name] = where / f"{name}.yaml"
        out[name].write_text(text)
    return out


def rows(cfg: dict[str, Path]) -> list[tuple[str, float, list[str], list[str]]]:
    """(label, floor, command A off the default path, command B its reference)."""
    real, quick = str(CONFIGS / "realistic.yaml"), str(CONFIGS / "quick.yaml")
    demo = str(CONFIGS / "nonlinear-demo.yaml")
    return [
        ("simulate realistic --policy robust --robust 0.2:0.8 vs optimal (100 runs)", 1.5,
         ["simulate", real, "--policy", "robust", "--robust", "0.2:0.8", "--runs", "100"],
         ["simulate", real, "--policy", "optimal", "--runs", "100"]),
        ("simulate quick --policy robust --robust 0.3:0.7 vs optimal", 1.5,
         ["simulate", quick, "--policy", "robust", "--robust", "0.3:0.7"],
         ["simulate", quick, "--policy", "optimal"]),
        ("optimize realistic vs the paper's physics, 63 slices", 1.5,
         ["optimize", real], ["optimize", str(cfg["paper63"])]),
        ("optimize three-sensors vs optimize quick", 1.5,
         ["optimize", str(CONFIGS / "three-sensors.yaml")], ["optimize", quick]),
        ("optimize fixed-wing vs the paper's physics, 42 slices", 1.5,
         ["optimize", str(CONFIGS / "fixed-wing.yaml")], ["optimize", str(cfg["paper42"])]),
        ("optimize quick --robust 0.2:0.8 vs optimize quick", 1.5,
         ["optimize", quick, "--robust", "0.2:0.8"], ["optimize", quick]),
        ("optimize realistic --robust 0.2:0.8 vs optimize realistic", 1.5,
         ["optimize", real, "--robust", "0.2:0.8"], ["optimize", real]),
        ("simulate 1000 runs, a detector and no spoof vs none (default scenario)", 1.5,
         ["simulate", str(cfg["detector"]), "--runs", "1000"], ["simulate", "--runs", "1000"]),
        ("simulate 1000 runs, a ramp spoof, chi2 + switch vs none", 1.5,
         ["simulate", str(cfg["ramp"]), "--runs", "1000"], ["simulate", "--runs", "1000"]),
        ("simulate nonlinear-demo trajectory + ekf vs hover + kf (20 runs)", 2.0,
         ["simulate", demo, "--plant", "nonlinear", "--controller", "trajectory",
          "--estimator", "ekf", "--runs", "20"],
         ["simulate", demo, "--plant", "nonlinear", "--controller", "hover", "--estimator",
          "kf", "--runs", "20"]),
        ("sweep realistic vs the paper's physics, the same size", 1.5,
         ["sweep", real], ["sweep", str(cfg["paper63"])]),
        ("simulate boat (4 states, D = 2) --policy robust vs optimal", 1.5,
         ["simulate", str(cfg["boat"]), "--policy", "robust"],
         ["simulate", str(cfg["boat"]), "--policy", "optimal"]),
    ]


def machine() -> str:
    import numba
    import numpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, numpy {numpy.__version__}, "
            f"numba {numba.__version__}")


def load() -> str:
    return "load %.1f %.1f %.1f" % os.getloadavg()


def timed(args: list[str], work: Path, jobs: int) -> tuple[float, float]:
    """(wall, CPU) seconds of one uncached run of ``securetrack ARGS``."""
    cmd, out = args[0], work / f"out-{time.monotonic_ns()}.h5"
    extra = ["-q", "-j", str(jobs), "-o", str(out)]
    if cmd in ("sweep", "optimize"):
        extra.append("--no-cache")
    else:  # simulate: a fresh cache for the slice 'optimal' computes
        extra += ["--cache-dir", str(work / f"cache-{time.monotonic_ns()}")]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "securetrack_cli", *args, *extra], cwd=work,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"securetrack {' '.join(args)} failed ({proc.returncode}):\n"
                         f"{proc.stderr[-2000:]}")
    out.unlink(missing_ok=True)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def warm(work: Path) -> None:
    """Compile (or load) every kernel the rows use, once, before any is timed (those this
    checkout has: the script also times a checkout from before some of them)."""
    code = ("from securetrack_cli.bound.kernels import compile as c\n"
            "from securetrack_cli.simulation import montecarlo as m, plant as p\n"
            "names = ('PAPER', 'ADJOINT', 'GENERAL', 'GENERAL_ADJOINT')\n"
            "extra = [p.RIGID_BODY] if hasattr(p, 'RIGID_BODY') else []\n"
            "sims = [getattr(m, n) for n in ('SIMULATION', 'INTEGRITY') if hasattr(m, n)]\n"
            "for k in [getattr(c, n) for n in names if hasattr(c, n)] + sims + extra:\n"
            "    c.ensure_compiled(k, print)\n")
    subprocess.run([sys.executable, "-c", code], cwd=work, check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs of each command (default 5)")
    ap.add_argument("--only", default="", help="comma-separated words: rows whose label "
                                               "contains one of them")
    ap.add_argument("--jobs", type=int, default=-1, help="-j of every command (default -1)")
    ap.add_argument("--list", action="store_true", help="print the rows and exit")
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-paths-") as tmp:
        work = Path(tmp)
        table = rows(scenarios(work))
        words = [w.strip() for w in opts.only.split(",") if w.strip()]
        if words:
            table = [r for r in table if any(w in r[0] for w in words)]
        if opts.list:
            for label, floor, a, b in table:
                print(f"{label} (floor {floor}x)\n  A: securetrack {' '.join(a)}\n"
                      f"  B: securetrack {' '.join(b)}")
            return
        print(f"machine: {machine()}")
        print(f"{opts.runs} runs of each command, A B A B, -j {opts.jobs}, uncached; "
              f"medians; {load()}")
        warm(work)
        head = (f"{'row':<72} {'A wall':>7} {'B wall':>7} {'ratio':>6} {'A cpu':>7} "
                f"{'B cpu':>7} {'ratio':>6} {'floor':>5}  load after")
        print(head)
        for label, floor, a, b in table:
            ta, tb = [], []
            for _ in range(opts.runs):
                ta.append(timed(a, work, opts.jobs))
                tb.append(timed(b, work, opts.jobs))
            wa, wb = (statistics.median(t[0] for t in ts) for ts in (ta, tb))
            ca, cb = (statistics.median(t[1] for t in ts) for ts in (ta, tb))
            mark = "" if wa / wb <= floor else "  over"
            print(f"{label:<72} {wa:>6.1f}s {wb:>6.1f}s {wa / wb:>5.2f}x {ca:>6.1f}s "
                  f"{cb:>6.1f}s {ca / cb:>5.2f}x {floor:>4.1f}x  {load()}{mark}", flush=True)


if __name__ == "__main__":
    main()
