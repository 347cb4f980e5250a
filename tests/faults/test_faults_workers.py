"""Helper processes that die: one loky worker killed with SIGKILL (as the out-of-memory
killer does), loky's resource tracker killed, a worker that segfaults.

The guarantees (README "Cache and resume"): a sweep either carries on, resubmitting the
lost slices (exit 0, the same numbers as a clean run, nothing on stderr), or, when workers
keep dying, stops with ONE line saying a worker died (exit 3), every finished slice in the
cache, and a rerun resumes. ``simulate`` stops with that one line and writes nothing.

Every task is slowed down in the process that computes it (faultkit.WORKER_SITE), and
each kill waits for a worker's "started" mark, so it always lands mid-task, on any machine.
"""
from __future__ import annotations

import os
import signal
from pathlib import Path

from faultkit import (GRID, assert_one_line_error, clean_j, children, entries, finish,
                      marked_pids, read_j, run, same, spawn_slow_workers, wait_for, write)

CACHE = Path("results/.cache")
ELEVEN = "name: w\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.1}\n" + GRID


def _worker_of(proc) -> int:
    """The pid of a worker (not the parent) that is computing a task right now."""
    wait_for(lambda: any(p != proc.pid for p in marked_pids()) or proc.poll() is not None,
             60, "a worker to start a task")
    assert proc.poll() is None, finish(proc)
    return next(p for p in marked_pids() if p != proc.pid)


def test_sigkill_of_one_worker_the_sweep_carries_on(capsys):
    cfg = write("w.yaml", ELEVEN)
    proc = spawn_slow_workers("sweep", cfg, "-q", "-j", "2", sleep=0.25)
    os.kill(_worker_of(proc), signal.SIGKILL)
    rc, out, err = finish(proc)
    assert rc == 0, err
    assert err == "", err
    assert "1 worker process died, their slices were computed again" in out, out
    assert "11 computed" in out
    assert same(read_j("results/w.h5"), clean_j(capsys, cfg))
    assert len(entries(CACHE)) == 11


def test_sigkill_of_the_resource_tracker_is_silent(capsys):
    cfg = write("w.yaml", ELEVEN)
    proc = spawn_slow_workers("sweep", cfg, "-q", "-j", "2", sleep=0.25)
    _worker_of(proc)
    trackers = [pid for pid, cmd in children(proc.pid)
                if "loky.backend.resource_tracker" in cmd]
    assert len(trackers) == 1, children(proc.pid)
    os.kill(trackers[0], signal.SIGKILL)
    rc, out, err = finish(proc)
    assert rc == 0, err
    assert err == "", err  # none of loky's tracebacks and warnings (47 lines for one kill)
    assert same(read_j("results/w.h5"), clean_j(capsys, cfg))


def test_a_worker_that_segfaults_every_time_stops_the_sweep_in_one_line(capsys):
    """The slice at alpha = 0.3 crashes its worker each time it is tried: after
    MAX_WORKER_DEATHS deaths the sweep stops; the finished slices are kept."""
    cfg = write("w.yaml", ELEVEN)
    proc = spawn_slow_workers("sweep", cfg, "-q", "-j", "2", sleep=0.2, crash_alpha=0.3)
    rc, out, err = finish(proc)
    line = assert_one_line_error(rc, out, err, "a worker process died 3 times", "SIGSEGV",
                                 "kept in the cache: rerun to resume", code=3)
    assert "Fatal Python error" not in err
    kept = len(entries(CACHE))
    assert f"{kept} of 11 slices are finished" in line, line
    assert not Path("results/w.h5").exists()
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")  # the crash was transient
    assert rc == 0 and f"{11 - kept} computed, {kept} from cache" in out, (out, err)
    assert "warning" not in err
    assert same(read_j("results/w.h5"), clean_j(capsys, cfg))


def test_sigkill_of_a_simulate_worker_is_one_line():
    # 250 runs: two chunks of montecarlo.CHUNK_RUNS = 125, one per worker
    cfg = write("s.yaml", "name: s\nwait: [0]\nalpha: [0.2]\n" + GRID
                + "simulation: {runs: 250, duration: 1.0}\n")
    proc = spawn_slow_workers("simulate", cfg, "--alpha", "0.2", "--wait", "0",
                              "--policy", "gps", "-q", "-j", "2", "--backend", "loky",
                              "-o", "sim.h5", sleep=1.0)  # processes: threads (the default)
    #                                                        cannot die on their own
    os.kill(_worker_of(proc), signal.SIGKILL)
    rc, out, err = finish(proc)
    assert_one_line_error(rc, out, err, "a worker process died", "SIGKILL",
                          "nothing was written", code=3)
    assert not Path("sim.h5").exists()
