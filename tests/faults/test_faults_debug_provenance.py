"""Unexpected errors and --debug; `show --check` as the file doctor (checksums + provenance)."""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import h5py
import pytest

import securetrack_cli.workflows.sweep as sweep_mod
from faultkit import SIM, TINY, assert_one_line_error, run, run_process, write


def _boom(*_a, **_k):
    raise RuntimeError("injected failure")


def test_unexpected_error_is_one_line_exit_1(capsys, monkeypatch):
    monkeypatch.setattr(sweep_mod, "run_sweep", _boom)
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    line = assert_one_line_error(rc, out, err, "RuntimeError", "injected failure",
                                 "--debug", code=1)
    assert line.startswith("internal error:")
    assert not Path("results/tiny.h5").exists()


def test_debug_shows_the_traceback_in_process(capsys, monkeypatch):
    monkeypatch.setattr(sweep_mod, "run_sweep", _boom)
    with pytest.raises(RuntimeError, match="injected failure"):
        run(capsys, "--debug", "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")


DRIVER = """\
import sys
import securetrack_cli.store.files as files
def _boom(*a, **k):
    raise RuntimeError("injected failure")
files.read_file = _boom
from securetrack_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("debug", [False, True])
def test_debug_in_a_real_process(capsys, debug):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1", "--no-cache")
    assert rc == 0, err
    args = (["--debug"] if debug else []) + ["show", "results/tiny.h5"]
    rc, out, err = run_process(*args, driver=DRIVER)
    assert rc == 1, err
    if debug:
        assert "Traceback (most recent call last)" in err
        assert err.strip().splitlines()[-1] == "RuntimeError: injected failure"
    else:
        assert_one_line_error(rc, out, err, "injected failure", "--debug", code=1)


# --------------------------------------------------------------------------- provenance


def _file(capsys, simulate: bool = False) -> Path:
    cfg = write("tiny.yaml", TINY + SIM)
    if simulate:
        rc, _, err = run(capsys, "simulate", cfg, "--alpha", "0.5", "--wait", "0", "-q",
                         "-j", "1", "--policy", "gps", "-o", "good.h5")
    else:
        rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache", "-o", "good.h5")
    assert rc == 0, err
    return Path("good.h5")


OTHER_SHA = hashlib.sha256(b"something else").hexdigest()
PROVENANCE_DAMAGE = {
    "created-garbage": ("created", "yesterday", "'created'"),
    "created-empty": ("created", "", "'created'"),
    "version-empty": ("securetrack_version", " ", "securetrack_version"),
    "physics-other": ("physics_sha256", OTHER_SHA, "physics_sha256"),
    "physics-not-hex": ("physics_sha256", "x" * 64, "physics_sha256"),
    "physics-missing": ("physics_sha256", None, "physics_sha256"),
    "config-sha-other": ("config_sha256", OTHER_SHA, "config_sha256"),
    "version-missing": ("securetrack_version", None, "not a securetrack file"),
}


@pytest.mark.parametrize("kind", ["sweep", "simulate"])
@pytest.mark.parametrize("case", sorted(PROVENANCE_DAMAGE))
def test_show_check_verifies_provenance(capsys, case, kind):
    good = _file(capsys, simulate=kind == "simulate")
    rc, out, err = run(capsys, "show", good, "--check")
    assert rc == 0 and "checksums  ok" in out, err
    attr, value, fragment = PROVENANCE_DAMAGE[case]
    bad = Path("bad.h5")
    shutil.copy(good, bad)
    with h5py.File(bad, "a") as f:
        if value is None:
            del f.attrs[attr]
        else:
            f.attrs[attr] = value
    rc, out, err = run(capsys, "show", bad, "--check")
    assert_one_line_error(rc, out, err, "bad.h5", fragment)
    assert "checksums  ok" not in out
