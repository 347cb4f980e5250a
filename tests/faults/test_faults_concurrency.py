"""Concurrency: three sweeps (one --force) on one config and cache; readers in a loop while
a sweep replaces the file they read."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from faultkit import (GRID, clean_j, entries, finish, read_j, run, run_gated_sweeps, same,
                      spawn, temps, write)

SIX = "name: six\nwait: [0]\nalpha: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]\n" + GRID


def test_three_concurrent_sweeps_one_forced(capsys):
    """Three sweeps of one config, the second with --force: each slice waits for a gate
    that opens only once all three are inside a slice (each holding its lock), so the three
    runs overlap by construction."""
    cfg = write("six.yaml", SIX)
    results = run_gated_sweeps(cfg, {"a": [], "b": ["--force"], "c": []})
    for rc, out, err in results:
        assert rc == 0, err
        assert "warning" not in err and "Traceback" not in err
    ref = clean_j(capsys, cfg)
    for n in "abc":
        assert same(read_j(f"{n}.h5"), ref), n
    assert "6 computed, 0 from cache" in results[1][1]  # --force read nothing
    assert len(entries(Path("results/.cache"))) == 6
    assert temps(Path(".")) == []
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "-o", "d.h5")
    assert rc == 0 and "all from cache" in out and "warning" not in err


OLD = "name: rw\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID
NEW = "name: rw\nwait: [0]\nalpha: [0.0, 0.25, 0.5, 0.75, 1.0]\n" + GRID


def test_readers_see_old_or_new_never_an_error(capsys):
    old_cfg, new_cfg = write("old.yaml", OLD), write("new.yaml", NEW)
    j_old, j_new = clean_j(capsys, old_cfg), clean_j(capsys, new_cfg)
    rc, _, err = run(capsys, "sweep", old_cfg, "-q", "-j", "1", "--no-cache")
    assert rc == 0, err
    target = Path("results/rw.h5")
    seen = {"old": 0, "new": 0}
    plots = 0
    for round_, cfg in enumerate((new_cfg, old_cfg, new_cfg)):  # three replacements
        writer = spawn("sweep", cfg, "-q", "-j", "1", "--no-cache", sleep=0.05)
        while True:
            done = writer.poll() is not None
            rc, out, err = run(capsys, "show", target, "--check")
            assert rc == 0 and "checksums  ok" in out, err
            j = read_j(target)
            assert same(j, j_old) or same(j, j_new)
            seen["old" if j.shape == j_old.shape else "new"] += 1
            if plots < 3 and round_ == plots:  # plot is slower: once per replacement
                rc, out, err = run(capsys, "plot", target, "-o", f"plots{round_}")
                assert rc == 0, err
                plots += 1
            if done:
                break
        rc, out, err = finish(writer)
        assert rc == 0, err
    assert same(read_j(target), j_new)
    assert seen["old"] and seen["new"], seen
    assert temps(Path("results")) == []
    assert np.isfinite(j_new[:, :, 1:, 1:]).any()
