"""`optimize` under faults, on a scalar plant given by `plant:` and `sensors:` (with the
paper's structure: its default search is the descent on the exact gradient and its
boundaries are exact roots, each slice task carrying its derivatives).

The guarantees are the sweep's (README "Cache and resume"): a kill at any moment loses only
the tasks in flight (slices and boundary tasks alike) and the rerun's file equals a clean run's;
SIGINT is one line, exit 130, finished tasks kept; a dead worker is one line, exit 3, or its
tasks are resubmitted; a damaged cache entry is named and recomputed; a full disk is one
line with the old file intact.

G has three slices and two class changes on its alpha axis (two boundary tasks): five
tasks, a few seconds in all. Tasks are slowed down in whichever process computes them
(faultkit.WORKER_SITE) where a kill must land mid-run.
"""
from __future__ import annotations

import os
import random
import resource
import signal
import time
from pathlib import Path

import numpy as np

from faultkit import (assert_one_line_error, blocked_on_flock, entries, finish, marked_pids,
                      run, run_process, spawn_slow_workers, temps, wait_for, write)
from securetrack_cli.store.files import read_optimize

CACHE = Path("results/.cache")
G = """\
name: g
plant:
  A: [[1.2]]
  B: [[1.0]]
  states: [x]
sensors:
  - {name: gps, measured: [x], noise: 1.0, jam: loss}
  - {name: camera, measured: [x], noise: 6.0}
noise: {process: [1.0], initial: [1.0]}
wait: [0]
alpha: [0.1, 0.5, 0.9]
"""
N_TASKS = 5
OUT = Path("results/g-optimize.h5")
FIELDS = ("J_star", "x", "policy", "regime", "J_grid")


def _clean(capsys) -> dict:
    """The arrays and boundaries of an uncached, uninterrupted run of G."""
    rc, out, err = run(capsys, "optimize", write("g.yaml", G), "-q", "-j", "1", "--no-cache",
                       "-o", "clean/g.h5")
    assert rc == 0 and f"{N_TASKS} tasks: {N_TASKS} computed" in out, (out, err)
    return _numbers("clean/g.h5")


def _numbers(path) -> dict:
    data = read_optimize(path)
    got = {name: np.asarray(getattr(data, name)) for name in FIELDS}
    got.update({f"boundary/{k}": np.asarray(v) for k, v in data.boundaries.items()})
    assert len(got["boundary/alpha"]) >= 2  # G has class changes: boundary tasks ran
    return got


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[k].shape == b[k].shape
        and np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")  # method: text
        for k in a)


def test_sigkill_at_seeded_moments_then_resume_equals_a_clean_run(capsys):
    """Three kills, each after a seeded number (0-1) of newly cached tasks plus a seeded
    pause (0-0.1 s) inside the next one (every task sleeps 0.4 s, -j 1): the kills land in
    slices and in boundary tasks; the resumed run computes only what is missing."""
    clean = _clean(capsys)
    rng = random.Random(21)
    for attempt in range(3):
        target = min(len(entries(CACHE)) + rng.randint(0, 1), N_TASKS - 1)
        pause = rng.uniform(0.0, 0.1)
        proc = spawn_slow_workers("optimize", "g.yaml", "-q", "-j", "1", sleep=0.4)
        try:
            wait_for(lambda: len(entries(CACHE)) >= target or proc.poll() is not None, 90,
                     f"{target} cached tasks")
            time.sleep(pause)
            assert proc.poll() is None, ("finished before the kill", finish(proc))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert not OUT.exists(), f"attempt {attempt}: a partial file was written"
        assert len(entries(CACHE)) < N_TASKS
    done = len(entries(CACHE))
    assert done >= 1
    rc, out, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")
    assert rc == 0 and "warning" not in err, err
    assert f"{N_TASKS - done} computed, {done} from cache" in out, out
    assert _same(_numbers(OUT), clean)


def test_sigint_is_130_and_keeps_the_finished_tasks(capsys):
    write("g.yaml", G)
    proc = spawn_slow_workers("optimize", "g.yaml", "-q", "-j", "1", sleep=0.4)
    try:
        wait_for(lambda: len(entries(CACHE)) >= 2 or proc.poll() is not None, 90,
                 "two cached tasks")
        assert proc.poll() is None, finish(proc)
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, 30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, err
    assert err.strip().splitlines() == [
        "interrupted: finished slices are kept in the cache; rerun to resume"], err
    assert not OUT.exists() and temps(Path("results")) == []
    done = len(entries(CACHE))
    assert 2 <= done < N_TASKS
    rc, out, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")
    assert rc == 0 and f"{N_TASKS - done} computed, {done} from cache" in out, (out, err)


def test_sigkill_of_a_worker_is_resubmitted_or_one_line(capsys):
    """-j 2 on loky: one worker killed inside its task."""
    clean = _clean(capsys)
    proc = spawn_slow_workers("optimize", "g.yaml", "-q", "-j", "2", "--backend", "loky",
                              sleep=1.0)
    try:
        wait_for(lambda: any(p != proc.pid for p in marked_pids()) or proc.poll() is not None,
                 90, "a worker to start a task")
        assert proc.poll() is None, finish(proc)
        victim = next(p for p in marked_pids() if p != proc.pid)
        os.kill(victim, signal.SIGKILL)
        rc, out, err = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    print(f"worker killed: exit {rc}")
    if rc == 0:
        assert err == "", err
        assert _same(_numbers(OUT), clean)
    else:
        assert_one_line_error(rc, out, err, "a worker process died", "SIGKILL", code=3)
        assert not OUT.exists()
        done = len(entries(CACHE))
        rc, out, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")
        assert rc == 0 and f"{done} from cache" in out, (out, err)
        assert _same(_numbers(OUT), clean)


#: one damage per cache entry (three slices, two boundary tasks)
DAMAGES = [lambda b: bytes(len(b)), lambda b: b[: len(b) // 2],
           lambda b: b[:-1] + bytes([b[-1] ^ 0x80]), lambda b: b[:10], lambda b: b + b"junk"]


def test_damaged_slice_and_boundary_entries_are_named_and_recomputed(capsys):
    clean = _clean(capsys)
    rc, _, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")
    assert rc == 0, err
    victims = entries(CACHE)
    assert len(victims) == N_TASKS
    for victim, hurt in zip(victims, DAMAGES):
        victim.write_bytes(hurt(victim.read_bytes()))
    rc, out, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")
    assert rc == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == N_TASKS, err
    assert all("damaged cache entry" in w and "recomputing" in w for w in warnings), err
    assert all(any(str(v) in w for w in warnings) for v in victims), err
    assert f"{N_TASKS} computed, 0 from cache" in out, out
    assert _same(_numbers(OUT), clean)
    rc, out, err = run(capsys, "optimize", "g.yaml", "-q", "-j", "1")  # repaired
    assert rc == 0 and "all from cache" in out and "warning" not in err, (out, err)


def test_full_disk_during_the_write_keeps_the_old_file(capsys):
    rc, _, err = run(capsys, "optimize", write("g.yaml", G), "-q", "-j", "1")
    assert rc == 0, err
    good = OUT.read_bytes()
    assert len(good) > 8192
    n_entries = len(entries(CACHE))

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))
    # every task from the cache, then the final HDF5 write meets the limit
    rc, out, err = run_process("optimize", "g.yaml", "-q", "-j", "1", preexec_fn=limit)
    assert_one_line_error(rc, out, err, str(OUT), "no space")
    assert OUT.read_bytes() == good
    assert temps(Path("results")) == [] and len(entries(CACHE)) == n_entries
    rc, out, err = run(capsys, "show", OUT, "--check")
    assert rc == 0 and "checksums  ok" in out, err


def test_two_concurrent_runs_compute_each_task_once(capsys):
    """Two runs of G started together (-j 1), every task held at a gate (its lock taken)
    until both runs are at work on it: each computing one, or one waiting for the lock of
    a task the other computes. Each task is computed once in all (one mark per computed
    task, faultkit.WORKER_SITE), the other run waits for it and reads it, and both files
    equal a clean run."""
    clean = _clean(capsys)
    procs = [spawn_slow_workers("optimize", "g.yaml", "-q", "-j", "1", "-o", f"{n}.h5",
                                sleep=0.05, gate="go") for n in "ab"]
    try:
        wait_for(lambda: len(marked_pids()) == 2 or any(blocked_on_flock(p.pid) for p in procs)
                 or any(p.poll() is not None for p in procs), 90, "both runs at work")
        assert all(p.poll() is None for p in procs), [finish(p) for p in procs]
        write("go", "")
        results = [finish(p, 180) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    computed = 0
    for rc, out, err in results:
        assert rc == 0 and "warning" not in err, err
        computed += int(out.split(" computed")[0].rsplit(" ", 1)[1]) \
            if " computed" in out else 0
    assert computed == N_TASKS, [r[1] for r in results]
    assert len(list(Path("marks").glob("start-*"))) == N_TASKS
    for n in "ab":
        assert _same(_numbers(f"{n}.h5"), clean), n


def test_a_study_killed_halfway_resumes_and_equals_a_clean_run(capsys):
    """A study of G over the GPS noise (two points, five tasks each), SIGKILLed once at
    least three tasks are cached (every task sleeps 0.3 s, -j 1): no file is written, the
    rerun computes only the missing tasks, and its numbers equal an uncached run's."""
    cfg = write("gs.yaml", G.replace("name: g\n", "name: gs\n", 1)
                + "study:\n  sensors.gps.noise: [1.0, 2.0]\n")
    out_path = Path("results/gs-study.h5")
    rc, out, err = run(capsys, "study", cfg, "-q", "-j", "1", "--no-cache", "-o", "clean.h5")
    assert rc == 0 and "10 tasks: 10 computed" in out, (out, err)
    proc = spawn_slow_workers("study", cfg, "-q", "-j", "1", sleep=0.3)
    try:
        wait_for(lambda: len(entries(CACHE)) >= 3 or proc.poll() is not None, 90,
                 "three cached tasks")
        assert proc.poll() is None, ("finished before the kill", finish(proc))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not out_path.exists(), "a partial file was written"
    done = len(entries(CACHE))
    assert 3 <= done < 10
    rc, out, err = run(capsys, "study", cfg, "-q", "-j", "1")
    assert rc == 0 and f"{10 - done} computed, {done} from cache" in out, (out, err)
    from securetrack_cli.store.files import read_study
    got, want = read_study(out_path), read_study("clean.h5")
    for name in ("J_star", "p_star", "q_star", "regime"):
        assert np.array_equal(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)),
                              equal_nan=True), name
