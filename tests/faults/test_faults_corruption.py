"""Corruption of cache entries and result files.

Cache entries (sha256 digest + .npy): any damage is reported naming the entry, the slice is
recomputed and the entry repaired. Result files: damage in a data region (the /sweep/J
chunks are gzip + fletcher32 + sha256; contiguous datasets sha256) makes show, show --check,
plot, simulate --sweep, optimize --sweep (and, for optimize files, simulate --optimize) exit 2
with one line naming the file, and print nothing from it.
Random flips anywhere (HDF5 metadata included) run in a subprocess: libhdf5 may crash on
damaged metadata; what is required there is no Python traceback, and never a wrong number.
"""
from __future__ import annotations

import hashlib
import io
import random
import shutil
from pathlib import Path

import numpy as np
import pytest

from faultkit import (GRID, SIM, TINY, assert_one_line_error, clean_j, data_region, entries,
                      flip, read_j, run, run_process, same, truncate, write, zero)

# --------------------------------------------------------------------------- cache entries


def _npy(value) -> bytes:
    buf = io.BytesIO()
    np.save(buf, value, allow_pickle=True)
    return buf.getvalue()


def _with_digest(body: bytes) -> bytes:
    return hashlib.sha256(body).digest() + body


CACHE_DAMAGE = {
    "empty": lambda b: b"",
    "truncate-10": lambda b: b[:10],
    "truncate-31": lambda b: b[:31],
    "digest-only": lambda b: b[:32],
    "truncate-last-byte": lambda b: b[:-1],
    "truncate-half": lambda b: b[: len(b) // 2],
    "zero-all": lambda b: bytes(len(b)),
    "zero-body": lambda b: b[:32] + bytes(len(b) - 32),
    "flip-digest": lambda b: bytes([b[0] ^ 1]) + b[1:],
    "flip-npy-magic": lambda b: b[:32] + bytes([b[32] ^ 1]) + b[33:],
    "flip-npy-header": lambda b: b[:45] + bytes([b[45] ^ 4]) + b[46:],
    "flip-last-data-byte": lambda b: b[:-1] + bytes([b[-1] ^ 0x80]),
    "appended": lambda b: b + b"junk",
    # valid digest, bad content: what a buggy writer (not a disk) could leave
    "digest-ok-not-npy": lambda b: _with_digest(b"not an npy file at all"),
    "digest-ok-pickled-object": lambda b: _with_digest(_npy(np.array([{"x": 1}], object))),
}


@pytest.mark.parametrize("damage", sorted(CACHE_DAMAGE))
def test_damaged_cache_entry_is_named_and_recomputed(capsys, damage):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    victim = entries(Path("results/.cache"))[0]
    victim.write_bytes(CACHE_DAMAGE[damage](victim.read_bytes()))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and str(victim) in warnings[0], err
    assert "damaged cache entry" in warnings[0] and "recomputing" in warnings[0]
    assert "1 computed, 1 from cache" in out
    assert same(read_j("results/tiny.h5"), clean_j(capsys, cfg))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")  # repaired
    assert rc == 0 and "all from cache" in out and "warning" not in err


def test_wrong_shape_entry_with_valid_digest_is_recomputed(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    victim = entries(Path("results/.cache"))[0]
    victim.write_bytes(_with_digest(_npy(np.zeros((2, 2)))))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "1 computed, 1 from cache" in out, (out, err)
    assert same(read_j("results/tiny.h5"), clean_j(capsys, cfg))


def test_damaged_cache_entry_used_by_simulate_is_recomputed(capsys):
    """simulate --policy optimal without --sweep reads the slice through the cache."""
    cfg = write("tiny.yaml", TINY + SIM)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    rc, out_good, err = run(capsys, "simulate", cfg, "--alpha", "0.5", "--wait", "0", "-q",
                            "-j", "1", "--policy", "optimal", "-o", "s1.h5")
    assert rc == 0, err
    for entry in entries(Path("results/.cache")):
        entry.write_bytes(bytes(entry.stat().st_size))
    rc, out, err = run(capsys, "simulate", cfg, "--alpha", "0.5", "--wait", "0", "-q",
                       "-j", "1", "--policy", "optimal", "-o", "s2.h5")
    assert rc == 0, err
    assert "damaged cache entry" in err
    assert out.replace("s2.h5", "s1.h5") == out_good  # the same policy and numbers


# --------------------------------------------------------------------------- result files


def _sweep_file(capsys) -> Path:
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY + SIM), "-q", "-j", "1",
                     "--no-cache", "-o", "good.h5")
    assert rc == 0, err
    return Path("good.h5")


def _damages(path: Path) -> dict[str, callable]:
    """Named damages of data regions (found through h5py) and of the file as a whole."""
    j0, j0n = data_region(path, "sweep/J", 0)
    j1, j1n = data_region(path, "sweep/J", 1)
    ps, psn = data_region(path, "sweep/p_star")
    al, aln = data_region(path, "sweep/alpha")
    size = path.stat().st_size
    return {
        "J-chunk0-first-byte": lambda f: flip(f, j0),
        "J-chunk0-middle": lambda f: flip(f, j0 + j0n // 2),
        "J-chunk0-fletcher32": lambda f: flip(f, j0 + j0n - 1, 0x01),
        "J-chunk1-middle": lambda f: flip(f, j1 + j1n // 2, 0x02),
        "J-chunk1-zeroed": lambda f: zero(f, j1, j1n),
        "p_star-low-bit": lambda f: flip(f, ps + 1, 0x01),  # a tiny change of a value
        "p_star-zeroed": lambda f: zero(f, ps, psn),
        "alpha-last-byte": lambda f: flip(f, al + aln - 1, 0x10),
        "truncated-to-0": lambda f: truncate(f, 0),
        "truncated-to-100": lambda f: truncate(f, 100),
        "truncated-before-J": lambda f: truncate(f, j0 + 1),
        "truncated-last-byte": lambda f: truncate(f, size - 1),
        "superblock-zeroed": lambda f: zero(f, 0, 512),
    }


DAMAGE_NAMES = ["J-chunk0-first-byte", "J-chunk0-middle", "J-chunk0-fletcher32",
                "J-chunk1-middle", "J-chunk1-zeroed", "p_star-low-bit", "p_star-zeroed",
                "alpha-last-byte", "truncated-to-0", "truncated-to-100", "truncated-before-J",
                "truncated-last-byte", "superblock-zeroed"]
READERS = {
    "show": ["show", "{f}"],
    "show-check": ["show", "{f}", "--check"],
    "plot": ["plot", "{f}", "-o", "plots"],
    "simulate": ["simulate", "tiny.yaml", "--sweep", "{f}", "--alpha", "0.5", "--wait", "0",
                 "--policy", "optimal", "-q", "-j", "1", "-o", "sim.h5"],
    "optimize": ["optimize", "tiny.yaml", "--sweep", "{f}", "-q", "-j", "1", "-o", "opt.h5"],
}


@pytest.mark.parametrize("damage", DAMAGE_NAMES)
def test_damaged_result_file_is_refused_by_every_reader(capsys, damage):
    good = _sweep_file(capsys)
    damaged = Path("bad[1].h5")  # brackets: no rich markup may eat the name
    shutil.copy(good, damaged)
    damages = _damages(good)
    assert sorted(damages) == sorted(DAMAGE_NAMES)
    damages[damage](damaged)
    assert damaged.read_bytes() != good.read_bytes()
    for reader, argv in READERS.items():
        rc, out, err = run(capsys, *[a.format(f=damaged) for a in argv])
        assert_one_line_error(rc, out, err, str(damaged))
        assert out == "", f"{reader} printed from a damaged file: {out!r}"
    assert not Path("plots").exists() and not Path("sim.h5").exists()
    assert not Path("opt.h5").exists()


def test_undamaged_copy_reads_fine(capsys):
    """The control of the test above: the readers accept the good file."""
    good = _sweep_file(capsys)
    for argv in READERS.values():
        rc, out, err = run(capsys, *[a.format(f=good) for a in argv])
        assert rc == 0, (argv, err)


RANDOM_FLIPS = 10


def test_random_flips_anywhere_no_traceback_no_wrong_numbers(capsys):
    """Flip one random bit anywhere (metadata included) and run `show --check` in a child.

    Allowed: exit 2 (detected), a negative code (libhdf5 crashed on damaged metadata:
    a documented limitation), or exit 0 with exactly the good file's output (the bit was in
    unused space or a field libhdf5 does not read). Never a traceback, never other output.
    """
    good = _sweep_file(capsys)
    rc, expected, err = run_process("show", good, "--check")
    assert rc == 0, err
    data = good.read_bytes()
    rng = random.Random(2024)
    outcomes = {"detected": 0, "harmless": 0, "crashed": 0}
    for _ in range(RANDOM_FLIPS):
        offset, bit = rng.randrange(len(data)), rng.randrange(8)
        blob = bytearray(data)
        blob[offset] ^= 1 << bit
        Path("good.h5").write_bytes(bytes(blob))  # same name: same expected output
        rc, out, err = run_process("show", "good.h5", "--check")
        assert "Traceback" not in err, (offset, bit, err)
        if rc == 2:
            assert_one_line_error(rc, out, err, "good.h5")
            assert "checksums  ok" not in out
            outcomes["detected"] += 1
        elif rc == 0:
            assert out == expected, (offset, bit)
            outcomes["harmless"] += 1
        else:
            assert rc < 0, (offset, bit, rc, err)
            outcomes["crashed"] += 1
    print(f"random flips: {outcomes}")


# --------------------------------------------------------------------------- optimize files

OPT = "name: opt\nwait: [0]\nalpha: [0.1, 0.2]\n" + SIM  # no class change: no bisection


@pytest.mark.parametrize("damage", ["J_star-zeroed", "policy-middle", "truncated-to-100",
                                    "truncated-last-byte"])
def test_damaged_optimize_file_is_refused_by_simulate_optimize(capsys, damage):
    rc, _, err = run(capsys, "optimize", write("opt.yaml", OPT), "-q", "-j", "1",
                     "--no-cache", "-o", "good-opt.h5")
    assert rc == 0, err
    good = Path("good-opt.h5")
    js, jsn = data_region(good, "optimize/J_star")
    po, pon = data_region(good, "optimize/policy")
    size = good.stat().st_size
    damaged = Path("bad[1]-opt.h5")
    shutil.copy(good, damaged)
    {"J_star-zeroed": lambda f: zero(f, js, jsn),
     "policy-middle": lambda f: flip(f, po + pon // 2),
     "truncated-to-100": lambda f: truncate(f, 100),
     "truncated-last-byte": lambda f: truncate(f, size - 1)}[damage](damaged)
    assert damaged.read_bytes() != good.read_bytes()
    for argv in (["simulate", "opt.yaml", "--optimize", damaged, "--alpha", "0.2", "--wait",
                  "0", "--policy", "optimal", "-q", "-j", "1", "-o", "sim.h5"],
                 ["show", damaged]):
        rc, out, err = run(capsys, *argv)
        assert_one_line_error(rc, out, err, str(damaged))
        assert out == ""
    assert not Path("sim.h5").exists()
    rc, out, err = run(capsys, "simulate", "opt.yaml", "--optimize", good, "--alpha", "0.2",
                       "--wait", "0", "--policy", "optimal", "-q", "-j", "1", "-o", "sim.h5")
    assert rc == 0, err  # the control: the undamaged file is read
