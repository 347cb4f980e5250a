"""Orphans: after ``kill -9`` of a run, its loky workers exit promptly, and so do the
resource trackers (they end when the last process holding their pipe is gone).

Every loky worker watches its parent from the moment it exists (loky's initializer,
parallel.start_worker), not only once it gets a task: a worker that had none when the parent
died would otherwise wait for work until loky's idle timeout (300 s). Each run carries an
environment tag (faultkit.TAG_ENV), so the test finds every process of it, one still
starting included, and kills whatever is left, pass or fail.
"""
from __future__ import annotations

import signal
import uuid

import pytest

from faultkit import (GRID, SIM, TAG_ENV, alive, children, finish, kill_tagged, loky_workers,
                      marked_pids, slow_worker_env, spawn, tagged, wait_for, write)

CONFIG = "name: o\nwait: [0]\nalpha: [0.0, 0.5, 1.0]\n" + GRID + SIM
RUNS = {
    "sweep": ["sweep", "o.yaml", "-q", "-j", "2", "-o", "o.h5"],  # loky: the default
    "optimize": ["optimize", "o.yaml", "-q", "-j", "2", "--backend", "loky", "-o", "opt.h5"],
    # two chunks of montecarlo.CHUNK_RUNS = 125 runs, one per worker
    "simulate": ["simulate", "o.yaml", "--alpha", "0.5", "--wait", "0", "--policy", "gps",
                 "--runs", "250", "-q", "-j", "2", "--backend", "loky", "-o", "sim.h5"],
}
#: slack for a loaded machine, not a benchmark: the watchdog looks every 0.5 s, and a worker
#: killed at start first finishes importing (benchmarks/bench_orphans.py measures it)
GONE_WITHIN = 20


def _kill_and_wait(proc, tag: str) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    wait_for(lambda: not tagged(tag), GONE_WITHIN,
             "every process of the killed run (workers, resource trackers) to exit")


@pytest.mark.parametrize("command", list(RUNS))
def test_workers_of_a_run_killed_at_start_exit(command):
    """SIGKILL as soon as the first loky worker appears: no worker has a task yet."""
    write("o.yaml", CONFIG)
    tag = uuid.uuid4().hex
    proc = spawn(*RUNS[command], extra_env={TAG_ENV: tag})
    try:
        wait_for(lambda: loky_workers(proc.pid) or proc.poll() is not None, 90,
                 "a loky worker to appear")
        assert proc.poll() is None, finish(proc)
        _kill_and_wait(proc, tag)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        kill_tagged(tag)


@pytest.mark.parametrize("command", ["sweep", "optimize"])
def test_workers_of_a_run_killed_mid_work_exit(command):
    """SIGKILL once a worker is inside a task (each sleeps 60 s, faultkit.WORKER_SITE);
    the other worker may be idle or in its own task."""
    write("o.yaml", CONFIG)
    tag = uuid.uuid4().hex
    proc = spawn(*RUNS[command], extra_env={**slow_worker_env(60), TAG_ENV: tag})
    try:
        wait_for(lambda: any(p != proc.pid for p in marked_pids()) or proc.poll() is not None,
                 90, "a worker to start a task")
        assert proc.poll() is None, finish(proc)
        workers = [p for p in marked_pids() if p != proc.pid]
        assert set(workers) <= set(loky_workers(proc.pid)), children(proc.pid)
        _kill_and_wait(proc, tag)
        assert not any(alive(p) for p in workers)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        kill_tagged(tag)
