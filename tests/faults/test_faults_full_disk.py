"""A full disk while writing: the result file's final write and a cache entry.

Simulated with a file-size limit (RLIMIT_FSIZE, as ``ulimit -f``) in the child process:
every write past the limit fails with EFBIG, as a write to a full disk fails with ENOSPC
(both are reported as "no space"). CPython ignores SIGXFSZ, so the limit does not kill.

The guarantees: exit 2 with one line naming the path and "no space"; the old result at the
output path byte for byte intact; no temporary file and no half-written cache entry left
(a later run trusts nothing it should not: no warning, numbers equal a clean run);
finished slices kept.
"""
from __future__ import annotations

import resource
from pathlib import Path

from faultkit import (GRID, assert_one_line_error, clean_j, entries, read_j, run, run_process,
                      same, temps, write)

CACHE = Path("results/.cache")
TINY = "name: full\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID
#: 21 x 21 grid: one cache entry is 3.7 kB, more than the 2 kB limit below
WIDE_GRID = ("grid:\n  p: {start: 0.0, stop: 1.0, step: 0.05}\n"
             "  q: {start: 0.0, stop: 1.0, step: 0.05}\n")


def _limit(nbytes: int):
    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return preexec


def test_full_disk_during_the_hdf5_write_keeps_the_old_file(capsys):
    cfg = write("full.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    target = Path("results/full.h5")
    good = target.read_bytes()
    assert len(good) > 8192  # the limit below cuts the new file's write
    n_entries = len(entries(CACHE))
    # --force: the slices are computed again (and fit the limit: 0.2 kB each), then the
    # final HDF5 write meets the limit
    rc, out, err = run_process("sweep", cfg, "-q", "-j", "1", "--force",
                               preexec_fn=_limit(8192))
    line = assert_one_line_error(rc, out, err, str(target), "no space")
    assert "Segmentation" not in err and "Warning" not in err, line
    assert target.read_bytes() == good
    assert temps(Path("results")) == []
    assert len(entries(CACHE)) == n_entries  # finished slices kept
    rc, out, err = run(capsys, "show", target, "--check")
    assert rc == 0 and "checksums  ok" in out, err
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "all from cache" in out and "warning" not in err, (out, err)


def test_full_disk_during_a_cache_write_with_workers(capsys):
    """-j 2: slices are in flight in the workers when the parent's cache write fails."""
    before = write("before.yaml", "name: c\nwait: [0]\nalpha: [0.0, 0.1]\n" + WIDE_GRID)
    cfg = write("c.yaml", "name: c\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.1}\n"
                + WIDE_GRID)
    rc, _, err = run(capsys, "sweep", before, "-q", "-j", "1")
    assert rc == 0, err
    target = Path("results/c.h5")
    good = target.read_bytes()
    kept = entries(CACHE)
    assert len(kept) == 2 and all(e.stat().st_size > 2048 for e in kept)
    rc, out, err = run_process("sweep", cfg, "-q", "-j", "2", preexec_fn=_limit(2048))
    line = assert_one_line_error(rc, out, err, str(CACHE), "no space")
    assert "finished slices are kept" in line
    assert "UserWarning" not in err and "cancelled" not in err, err  # joblib's own warning
    assert target.read_bytes() == good
    assert entries(CACHE) == kept  # no half-written entry took a slice's name
    assert temps(CACHE) == [] and temps(Path("results")) == []
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "9 computed, 2 from cache" in out, (out, err)
    assert "warning" not in err, err
    assert same(read_j(target), clean_j(capsys, cfg))
