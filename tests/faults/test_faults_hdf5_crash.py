"""Damaged metadata that makes libhdf5 itself segfault: `show`, `show --check`, `plot`,
`simulate --sweep`, `simulate --optimize` and `optimize --sweep` give one line (exit 2), because the file is first read in a forked child
(store.probe_readable), not a bare segmentation fault (exit 139).

The crashing byte is found by the test itself (a forked reader per flipped byte over a
window of the metadata of a fresh file): it depends on the HDF5 library's layout, so where
no flip in the window crashes this library, the test says so and skips.
"""
from __future__ import annotations

import faulthandler
import os
import shutil
import signal
from pathlib import Path

import h5py
import pytest

from faultkit import GRID, assert_one_line_error, run, run_process, write
from securetrack_cli.store import common as store

TINY = "name: tiny\nwait: [0]\nalpha: [0.0, 0.5]\n" + GRID
#: where flips crashed h5py 3.16 / HDF5 2.0 in this file (object headers of the datasets)
WINDOW = range(840, 1240)


def _crashes(path: Path) -> bool:
    """Whether reading all of ``path`` kills a forked child (independent of the tool)."""
    def read(_name, obj) -> None:
        dict(obj.attrs)
        if isinstance(obj, h5py.Dataset):
            obj[()]

    pid = os.fork()
    if pid == 0:
        try:
            faulthandler.disable()  # pytest's: no dump of the expected crash
            with h5py.File(path, "r") as f:
                dict(f.attrs)
                f.visititems(read)
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status)


def _crashing_copy(good: Path) -> Path:
    data = good.read_bytes()
    bad = Path("bad.h5")
    for offset in WINDOW:
        damaged = bytearray(data)
        damaged[offset] ^= 0xFF
        bad.write_bytes(damaged)
        if _crashes(bad):
            return bad
    pytest.skip(f"no single flipped byte in {WINDOW} crashes this HDF5 library")


def test_a_file_that_crashes_libhdf5_is_one_line_for_show_plot_and_simulate(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "-o", "good.h5")
    assert rc == 0, err
    bad = _crashing_copy(Path("good.h5"))
    for args in (("show", bad), ("show", bad, "--check"), ("plot", bad, "-o", "plots"),
                 ("simulate", cfg, "--alpha", "0", "--wait", "0", "--policy", "optimal",
                  "--sweep", bad, "-o", "sim.h5", "-q", "-j", "1"),
                 ("optimize", cfg, "--sweep", bad, "-o", "opt.h5", "-q", "-j", "1")):
        rc, out, err = run_process(*args)
        assert_one_line_error(rc, out, err, str(bad), "crashed the HDF5 library", "SIGSEGV")
        assert out == ""
    assert not Path("plots").exists() or not any(Path("plots").iterdir())
    assert not Path("sim.h5").exists() and not Path("opt.h5").exists()


def test_the_guard_turns_a_crash_of_the_reading_child_into_one_line(capsys, monkeypatch):
    """The mechanism alone, whatever the library: a child reader killed by SIGSEGV."""
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1", "-o",
                     "good.h5")
    assert rc == 0, err
    shutil.copy("good.h5", "copy.h5")
    with monkeypatch.context() as m:
        m.setattr(store, "_read_everything", lambda path: os.kill(os.getpid(), signal.SIGSEGV))
        for args in (("show", "copy.h5"), ("plot", "copy.h5", "-o", "plots"),
                     ("optimize", "tiny.yaml", "--sweep", "copy.h5", "-o", "opt.h5", "-q"),
                     ("simulate", "tiny.yaml", "--alpha", "0", "--wait", "0", "--policy",
                      "optimal", "--optimize", "copy.h5", "-o", "sim.h5", "-q")):
            rc, out, err = run(capsys, *args)
            assert_one_line_error(rc, out, err, "copy.h5", "crashed the HDF5 library")
            assert out == ""
    assert not Path("opt.h5").exists() and not Path("sim.h5").exists()
    rc, out, err = run(capsys, "show", "copy.h5", "--check")  # an undamaged file passes
    assert rc == 0 and "checksums  ok" in out, err
