"""Interruption: SIGKILL at random moments, then resume; SIGINT (parent and process group).

The guarantees under test (README "Cache and resume", "Result files"): a kill at any moment
loses only slices in flight; the rerun's file equals an uninterrupted run's; a good file
already at the output path is never replaced by a partial one (its bytes stay the same and
``show --check`` passes on it at every kill) until a run completes.
"""
from __future__ import annotations

import os
import random
import signal
import time
from pathlib import Path

import pytest

from faultkit import (GRID, clean_j, entries, finish, read_j, run, same, spawn,
                      spawn_slow_workers, temps, wait_for, write)

CACHE = Path("results/.cache")
MANY = "name: many\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.1}\n" + GRID
OLD = "name: many\nwait: [0]\nalpha: [0.0]\n" + GRID
MANY21 = "name: many\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.05}\n" + GRID


def _good_file(capsys) -> bytes:
    """A complete, valid results/many.h5 from another config; its bytes."""
    rc, _, err = run(capsys, "sweep", write("old.yaml", OLD), "-q", "-j", "1", "--no-cache")
    assert rc == 0, err
    return Path("results/many.h5").read_bytes()


@pytest.mark.parametrize("jobs,sleep,seed", [("1", 0.3, 11), ("2", 0.25, 12)],
                         ids=["j1-slowed", "j2-workers-slowed"])
def test_sigkill_at_random_moments_then_resume(capsys, jobs, sleep, seed):
    """Four kills, each after a seeded random number (0-2) of newly cached slices plus a
    seeded random pause (0-0.1 s) inside the next slice. Every slice sleeps ``sleep`` s in
    the process computing it (the parent with -j 1, the workers with -j 2), and at least 7
    of the 21 slices are left at every kill, so each kill lands mid-sweep on any machine
    (no wall-clock delay that a fast machine could outrun)."""
    good = _good_file(capsys)
    cfg = write("many.yaml", MANY21)
    n_slices = len(clean_j(capsys, cfg).reshape(-1, *read_j("clean/ref.h5").shape[2:]))
    assert n_slices == 21
    rng = random.Random(seed)
    kills = 0
    current = good
    for attempt in range(4):
        target = len(entries(CACHE)) + rng.randint(0, 2)
        pause = rng.uniform(0.0, 0.1)
        if jobs == "1":
            proc = spawn("sweep", cfg, "-q", "-j", jobs, sleep=sleep)
        else:
            proc = spawn_slow_workers("sweep", cfg, "-q", "-j", jobs, sleep=sleep)
        wait_for(lambda: len(entries(CACHE)) >= target or proc.poll() is not None, 60,
                 f"{target} cached slices")
        time.sleep(pause)
        assert proc.poll() is None, ("the sweep finished before the kill", finish(proc))
        proc.send_signal(signal.SIGKILL)
        kills += 1
        proc.wait(timeout=60)
        now = Path("results/many.h5").read_bytes()
        if now != current:  # the run got as far as its rename: then it is complete
            assert same(read_j("results/many.h5"), read_j("clean/ref.h5")), \
                f"attempt {attempt}: a partial file replaced a good one"
            current = now
        # whatever is at the path verifies, at every kill
        rc, out, err = run(capsys, "show", "results/many.h5", "--check")
        assert rc == 0 and "checksums  ok" in out, err
        assert len(entries(CACHE)) <= n_slices
    assert kills == 4
    done = len(entries(CACHE))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert "warning" not in err  # no damaged entry was left behind by a kill
    if done:
        assert f"{done} from cache" in out or "all from cache" in out, out
    assert same(read_j("results/many.h5"), read_j("clean/ref.h5"))
    rc, out, err = run(capsys, "show", "results/many.h5", "--check")
    assert rc == 0, err
    # a kill in the final write can leave a temporary file (never read: not *.h5/*.npy)
    for tmp in temps(Path("results")):
        assert tmp.name.startswith("."), tmp


def test_sigkill_during_final_write_keeps_the_old_file(capsys):
    """Kill exactly while the output file is being written (the /sweep writer slowed down)."""
    good = _good_file(capsys)
    cfg = write("many.yaml", MANY)
    driver = """\
import sys, time
import securetrack_cli.store.sweep as sweep_store
_write = sweep_store.write
def _slow(*a, **k):
    _write(*a, **k)
    open("writing", "w").close()
    time.sleep(30)
sweep_store.write = _slow
from securetrack_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""
    proc = spawn("sweep", cfg, "-q", "-j", "1", driver=driver)
    try:
        wait_for(lambda: Path("writing").exists() or proc.poll() is not None, 60,
                 "the final write")
        assert proc.poll() is None, finish(proc)
        assert temps(Path("results")), "expected the data in a temporary file"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert Path("results/many.h5").read_bytes() == good
    rc, out, err = run(capsys, "show", "results/many.h5", "--check")
    assert rc == 0, err
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "all from cache" in out, (out, err)  # every slice was cached
    assert same(read_j("results/many.h5"), clean_j(capsys, cfg))


def test_sigint_keeps_good_file_and_slices(capsys):
    """SIGINT to the parent (kill -INT): one line, 130, good file intact, slices kept."""
    good = _good_file(capsys)
    cfg = write("many.yaml", MANY)
    proc = spawn("sweep", cfg, "-q", "-j", "1", sleep=0.2)
    try:
        wait_for(lambda: len(entries(CACHE)) >= 3 or proc.poll() is not None, 60,
                 "three cached slices")
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, 30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, err
    assert err.strip().splitlines() == [
        "interrupted: finished slices are kept in the cache; rerun to resume"], err
    assert Path("results/many.h5").read_bytes() == good
    assert temps(Path("results")) == []
    done = len(entries(CACHE))
    assert done >= 3
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and f"{11 - done} computed, {done} from cache" in out, (out, err)


def test_ctrl_c_to_process_group_with_workers(capsys):
    """Ctrl-C at a terminal signals the whole process group, loky workers included. Each
    slice sleeps 0.25 s in its worker: 9 of 11 slices are left at the signal however fast
    the machine."""
    cfg = write("many.yaml", MANY)
    proc = spawn_slow_workers("sweep", cfg, "-q", "-j", "2", sleep=0.25,
                              start_new_session=True)
    try:
        wait_for(lambda: len(entries(CACHE)) >= 2 or proc.poll() is not None, 60,
                 "two cached slices")
        assert proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)
        rc, out, err = finish(proc, 30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 130, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("interrupted: finished slices are kept"), err
    assert temps(Path("results")) == []
    assert not Path("results/many.h5").exists()
    done = len(entries(CACHE))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and f"{done} from cache" in out, (out, err)
    # workers ignore SIGINT once they run a task (parallel.quiet_worker): one line only
    assert len(lines) == 1, err
