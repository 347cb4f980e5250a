"""Orphans: after ``kill -9`` of a sweep, its loky workers exit promptly (a watchdog thread
in every worker watches the parent; parallel._watch_parent), and so do the resource trackers
(they end when the last process holding their pipe is gone).

Each slice sleeps 60 s in the worker that computes it (faultkit.WORKER_SITE), so without
the watchdog the workers would still be there long after the time this test allows.
"""
from __future__ import annotations

import os
import signal

from faultkit import (GRID, alive, children, finish, marked_pids, spawn_slow_workers,
                      wait_for, write)


def test_workers_of_a_killed_sweep_exit_within_seconds():
    cfg = write("o.yaml", "name: o\nwait: [0]\nalpha: [0.0, 0.5, 1.0]\n" + GRID)
    proc = spawn_slow_workers("sweep", cfg, "-q", "-j", "2", sleep=60)
    helpers: list[int] = []
    try:
        wait_for(lambda: len([p for p in marked_pids() if p != proc.pid]) >= 2
                 or proc.poll() is not None, 60, "both workers to start a slice")
        assert proc.poll() is None, finish(proc)
        helpers = [pid for pid, _cmd in children(proc.pid)]
        workers = [p for p in marked_pids() if p != proc.pid]
        assert set(workers) <= set(helpers) and len(helpers) >= 3, children(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # the watchdog polls every 0.5 s; 20 s is slack for a loaded machine, not a benchmark
        wait_for(lambda: not any(alive(p) for p in helpers), 20,
                 "the workers and resource trackers of the killed sweep to exit")
    finally:
        for pid in helpers:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
