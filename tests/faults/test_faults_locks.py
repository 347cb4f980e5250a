"""Duplicated work: a per-slice advisory lock (fcntl.flock) in the cache.

A slice is computed only by the process holding its lock; another sweep of the same config
waits for it and then reads it from the cache. A lock held by a dead process never blocks
(the kernel drops it with the process).
"""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from faultkit import (GRID, assert_overlapped, blocked_on_flock, clean_j, computed, entries,
                      env, finish, read_j, run, same, slices_started, spawn, temps,
                      wait_for, write)

CACHE = Path("results/.cache")
ONE = "name: one\nwait: [0]\nalpha: [0.5]\n" + GRID
SIX = "name: six\nwait: [0]\nalpha: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]\n" + GRID

#: holds the lock of the one slice of ONE: "locked" once it has it; on a line on stdin
#: computes the slice, writes the entry, releases, prints "done"
HOLDER = """\
import sys
import numpy as np
from securetrack_cli.scenario.load import load_config
from securetrack_cli.store.cache import SliceCache
from securetrack_cli.workflows.keys import sweep_slice_key as slice_key
from securetrack_cli.workflows.sweep import compute_slice
s = load_config(sys.argv[1])
cache = SliceCache(sys.argv[2])
key = slice_key(s, 0, 0.5)
lock = cache.try_lock(key)
assert lock is not None
print("locked", flush=True)
sys.stdin.readline()
cache.put(key, compute_slice(s.system(), 0, 0.5, np.asarray(s.p), np.asarray(s.q),
                             s.tol, s.max_iter))
lock.release()
print("done", flush=True)
sys.stdin.readline()
"""


def _holder(cfg: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(cfg), str(CACHE)], env=env(),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_sweep_waits_for_the_slice_another_computes_and_reuses_it(capsys):
    cfg = write("one.yaml", ONE)
    holder = _holder(cfg)
    try:
        sweep = spawn("sweep", cfg, "-j", "1")  # not -q: the waiting line
        wait_for(lambda: blocked_on_flock(sweep.pid) or sweep.poll() is not None, 60,
                 "the sweep to wait for the slice lock")
        assert sweep.poll() is None, finish(sweep)
        assert not entries(CACHE)
        holder.stdin.write("go\n")
        holder.stdin.flush()
        assert holder.stdout.readline().strip() == "done"
        rc, out, err = finish(sweep)
    finally:
        holder.kill()
        holder.wait()
    assert rc == 0, err
    assert "all from cache" in out, out  # read what the other process computed
    assert "waiting for another securetrack run that is computing 1 slices" in err, err
    assert same(read_j("results/one.h5"), clean_j(capsys, cfg))
    assert list(CACHE.rglob("*.lock")) == []


def test_a_lock_held_by_a_killed_process_does_not_block(capsys):
    cfg = write("one.yaml", ONE)
    holder = _holder(cfg)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert list(CACHE.rglob("*.lock")), "the killed holder's lock file stays behind"
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "1 computed, 0 from cache" in out, (out, err)
    assert list(CACHE.rglob("*.lock")) == []


def test_a_lock_held_by_a_killed_sweep_does_not_block(capsys):
    """A real sweep killed with SIGKILL in the middle of a slice (60 s each): the rerun
    takes that slice's lock at once and computes it."""
    cfg = write("one.yaml", ONE)
    proc = spawn("sweep", cfg, "-q", "-j", "1", sleep=60)
    try:
        wait_for(lambda: list(CACHE.rglob("*.lock")) or proc.poll() is not None, 60,
                 "the sweep to lock its slice")
        assert proc.poll() is None, finish(proc)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "1 computed, 0 from cache" in out, (out, err)


def test_two_concurrent_sweeps_compute_every_slice_once(capsys):
    """The first sweep finishes one slice and is then held in its second (a gate, its lock
    held); the second sweep starts, reads the finished slice and computes one nobody holds;
    only then is the first let go. The runs overlap by construction, and between them they
    compute every slice exactly once."""
    cfg = write("six.yaml", SIX)
    first = spawn("sweep", cfg, "-q", "-j", "1", "-o", "a.h5", sleep=0.2, events="a.events",
                  gate="go", gate_free=1)
    second = None
    try:
        wait_for(lambda: slices_started("a.events") == 2 or first.poll() is not None, 60,
                 "the first sweep to finish a slice and start the next")
        assert first.poll() is None, finish(first)
        assert len(entries(CACHE)) == 1
        second = spawn("sweep", cfg, "-q", "-j", "1", "-o", "b.h5", sleep=0.2,
                       events="b.events")
        wait_for(lambda: slices_started("b.events") or second.poll() is not None, 60,
                 "the second sweep to start a slice")
        assert first.poll() is None, finish(first)
        write("go", "")
        (rc_a, out_a, err_a), (rc_b, out_b, err_b) = finish(first), finish(second)
    finally:
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
    assert rc_a == 0 and rc_b == 0, (err_a, err_b)
    assert err_a == "" and err_b == "", (err_a, err_b)
    assert_overlapped("a.events", "b.events")
    # each slice computed by exactly one of them, and each computed some
    assert computed(out_a) + computed(out_b) == 6, (out_a, out_b)
    assert computed(out_a) >= 2 and computed(out_b) >= 1, (out_a, out_b)
    ref = clean_j(capsys, cfg)
    assert same(read_j("a.h5"), ref) and same(read_j("b.h5"), ref)
    assert len(entries(CACHE)) == 6
    assert list(CACHE.rglob("*.lock")) == [] and temps(Path(".")) == []
