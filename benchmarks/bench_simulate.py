"""Benchmark of the closed-loop Monte Carlo (securetrack_cli.simulation).

1. The production path (simulate_batch: the compiled kernel of simulation/kernel.py) against the
   plain per-run, per-step numpy loop (simulate_plain) on the same draws for a subset of
   runs: time per run, ratio, max abs difference of every output array.
2. The production call: RUNS runs x STEPS steps x 3 policies on the linear plant with
   its chunks on 2 worker threads (at most 6 s), repeated REPEAT times (median reported).
The machine is shared: timings vary with its load (printed).

Scenario: the paper's (Section V): quadrotor of V-A, C = I, W = V1 = I, V2 = 4 I,
X0 = 0.01 I, Q = I, R = I, circle of radius 30 m about (0, 0, 30), period 60 s, 60 s.
Run from the repository root:  python benchmarks/bench_simulate.py
"""
from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from securetrack_cli.model import quadrotor as model
from securetrack_cli.simulation import montecarlo as simulate  # noqa: E402
from securetrack_cli.simulation.inputs import SimulationInputs, draw_runs  # noqa: E402
from securetrack_cli.simulation.plain import simulate_plain  # noqa: E402
from securetrack_cli.simulation.tracker import Tracker  # noqa: E402
from securetrack_cli.workflows.parallel import chunk_mapper  # noqa: E402

RUNS, SUBSET, ALPHA, WAIT, SEED, REPEAT = 1000, 10, 0.2, 1, 2024, 3
FLOOR = 6.0
POLICIES = {"gps": (0.0, 1.0), "camera": (1.0, 0.0), "mixed": (0.3, 0.6)}


def blas_info() -> str:
    try:
        from threadpoolctl import threadpool_info

        return "; ".join(f"{d.get('internal_api')} {d.get('version')} threads={d.get('num_threads')}"
                         for d in threadpool_info() if d.get("user_api") == "blas")
    except ImportError:
        pass
    try:
        cfg = np.show_config(mode="dicts")
        blas = cfg["Build Dependencies"]["blas"]
        return f"{blas.get('name')} {blas.get('version', '')} (numpy.show_config)"
    except Exception as exc:  # pragma: no cover - depends on the numpy build
        return f"unknown ({exc})"


def paper_inputs() -> SimulationInputs:
    a, b = model.linear_model()
    eye = np.eye(12)
    return SimulationInputs.from_matrices(A=a, B=b, C=eye, W=eye, V1=eye, V2=4 * eye,
                                          X0=0.01 * eye, Q=eye, R=np.eye(4),
                                          center=(0.0, 0.0, 30.0), radius=30.0, period=60.0,
                                          duration=60.0, sample_time=0.1)


def main() -> None:
    inputs = paper_inputs()
    steps = inputs.steps
    print(f"machine: {platform.platform()}, python {platform.python_version()}, "
          f"os.cpu_count()={os.cpu_count()}, numpy {np.__version__}, BLAS: {blas_info()}")
    print(f"load average: {os.getloadavg()}")
    simulate.warmup()   # compile / load the kernel before timing
    print(f"scenario: paper V-C, alpha={ALPHA}, D={WAIT}, steps={steps}, policies={POLICIES}")

    # 1. vectorised vs plain loop on the same SUBSET runs, one policy
    draws = draw_runs(SEED, RUNS, range(SUBSET), 12, 12, steps)
    tracker = Tracker.build(inputs)
    p, q = POLICIES["mixed"]
    t0 = time.perf_counter()
    fast = simulate.simulate_batch(inputs, tracker, (p, q), ALPHA, WAIT, draws)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    slow = simulate_plain(inputs, (p, q), ALPHA, WAIT, draws)
    t_slow = time.perf_counter() - t0
    diff = max(float(np.max(np.abs(fast[k].astype(float) - slow[k].astype(float)))) for k in fast)
    print(f"[{SUBSET} runs x {steps} steps, policy (p, q) = ({p}, {q})]")
    print(f"  plain loop : {t_slow / SUBSET * 1e3:8.2f} ms/run")
    print(f"  production : {t_fast / SUBSET * 1e3:8.2f} ms/run (batch of {SUBSET})")
    print(f"  ratio plain/production: {t_slow / t_fast:.1f}x; max abs difference {diff:.3e}")
    big = draw_runs(SEED, RUNS, range(simulate.CHUNK_RUNS), 12, 12, steps)
    t0 = time.perf_counter()
    simulate.simulate_batch(inputs, tracker, (p, q), ALPHA, WAIT, big)
    t_big = time.perf_counter() - t0
    print(f"  production : {t_big / simulate.CHUNK_RUNS * 1e3:8.2f} ms/run (batch of "
          f"{simulate.CHUNK_RUNS} = CHUNK_RUNS); ratio plain/production {t_slow / SUBSET / (t_big / simulate.CHUNK_RUNS):.1f}x")

    # 2. production call
    times = []
    for _ in range(REPEAT):
        done = []
        t0 = time.perf_counter()
        res = simulate.run_policies(inputs, POLICIES, ALPHA, WAIT, RUNS, SEED, plant="linear",
                                    map_chunks=chunk_mapper(2), progress=done.append)
        times.append(time.perf_counter() - t0)
    elapsed = float(np.median(times))
    verdict = "OK" if elapsed <= FLOOR else "TOO SLOW"
    print(f"[run_policies: {RUNS} runs x {steps} steps x {len(POLICIES)} policies, linear, "
          f"2 worker threads] median {elapsed:.2f} s of {', '.join(f'{t:.2f}' for t in times)} "
          f"(floor {FLOOR:g} s: {verdict}); progress calls {len(done)} summing to {sum(done)}")
    # the same work in this process: CPU time, which the machine's load barely changes
    c0, w0 = time.process_time(), time.perf_counter()
    simulate.run_policies(inputs, POLICIES, ALPHA, WAIT, RUNS, SEED, plant="linear")
    cpu, wall1 = time.process_time() - c0, time.perf_counter() - w0
    print(f"  the same work in one thread: {cpu:.2f} s CPU ({wall1:.2f} s wall; CPU/wall "
          f"{cpu / wall1:.2f} shows the share of a core this process got) -> "
          f"{cpu / 2:.2f} s on 2 free cores")
    print(f"  plain loop projected for the same work: {t_slow / SUBSET * RUNS * len(POLICIES) / 2:.0f} s "
          f"on 2 cores -> {t_slow / SUBSET * RUNS * len(POLICIES) / 2 / elapsed:.0f}x")
    print(f"load average: {os.getloadavg()}")
    for row in simulate.policy_summaries(res.time, res.policies):
        print(f"  {row['policy']:7s} rms={row['rms_error']:.3f} m, rms(t>=10s)={row['rms_error_settled']:.3f} m, "
              f"cost={row['cost_mean']:.1f} [{row['cost_ci95'][0]:.1f}, {row['cost_ci95'][1]:.1f}], "
              f"tr(Pi) ss={row['trace_cov_ss']:.3f}+-{row['trace_cov_ss_se']:.3f} vs J_bound={row['J_bound']:.3f}")


if __name__ == "__main__":
    main()
