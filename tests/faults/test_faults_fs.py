"""File-system faults: missing, unwritable or wrong-kind output paths and cache
directories; scenario names that try to leave the output directory."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from faultkit import (GRID, SIM, TINY, assert_one_line_error, entries, files_under, run,
                      temps, write)


def test_missing_output_directories_are_created(capsys):
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1",
                       "-o", "a/b/c/out.h5")
    assert rc == 0, err
    assert Path("a/b/c/out.h5").is_file() and temps(Path("a")) == []
    rc, out, err = run(capsys, "plot", "a/b/c/out.h5", "-o", "x/y/plots")
    assert rc == 0, err
    assert list(Path("x/y/plots").glob("*.png"))


def test_unwritable_output_directory_refused_before_work(capsys):
    """As root os.access() says yes everywhere; /proc refuses new files even to root."""
    if not Path("/proc/self").is_dir():
        pytest.skip("no /proc")
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1",
                       "-o", "/proc/out.h5")
    assert_one_line_error(rc, out, err, "/proc", "not writable")
    assert entries(Path("results/.cache")) == []  # refused before the sweep


def test_immutable_output_directory(capsys):
    chattr = shutil.which("chattr")
    if chattr is None:
        pytest.skip("chattr is not installed")
    Path("locked").mkdir()
    if subprocess.run([chattr, "+i", "locked"], capture_output=True).returncode != 0:
        pytest.skip("this file system does not support chattr +i")
    try:
        rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1",
                           "-o", "locked/out.h5")
        assert_one_line_error(rc, out, err, "locked", "not writable")
    finally:
        subprocess.run([chattr, "-i", "locked"], check=True)
    assert entries(Path("results/.cache")) == []


@pytest.mark.parametrize("where", ["plain/c", "plain"])
def test_cache_directory_under_a_regular_file(capsys, where):
    Path("plain").write_text("a regular file")
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1",
                       "--cache-dir", where)
    assert_one_line_error(rc, out, err, where, "cache")
    assert "damaged cache entry" not in err and "warning" not in err
    assert not Path("results/tiny.h5").exists()
    assert Path("plain").read_text() == "a regular file"


def test_simulate_output_is_a_directory(capsys):
    Path("out.h5").mkdir()
    rc, out, err = run(capsys, "simulate", write("tiny.yaml", TINY + SIM), "--alpha", "0.5",
                       "--wait", "0", "--policy", "gps", "-q", "-j", "1", "-o", "out.h5")
    assert_one_line_error(rc, out, err, "out.h5", "is a directory")


def test_plot_output_is_a_regular_file(capsys):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    Path("plots").write_text("not a directory")
    rc, out, err = run(capsys, "plot", "results/tiny.h5", "-o", "plots")
    assert_one_line_error(rc, out, err, "plots", "not a directory")
    assert Path("plots").read_text() == "not a directory"


EVIL_NAMES = ["../evil", "a/b", "..", "../../x", "/abs/x", "a\\b", "..\\evil", ".hidden",
              "results/../../evil"]


@pytest.mark.parametrize("name", EVIL_NAMES)
@pytest.mark.parametrize("command", ["sweep", "simulate"])
def test_name_cannot_leave_the_output_directory(capsys, tmp_path, name, command):
    work = tmp_path / "work"
    work.mkdir()
    os.chdir(work)
    cfg = write("evil.yaml", f"name: {json.dumps(name)}\nwait: [0]\nalpha: [0.5]\n"
                + GRID + SIM)
    before = files_under(tmp_path)
    extra = (["--alpha", "0.5", "--wait", "0", "--policy", "gps"] if command == "simulate"
             else [])
    rc, out, err = run(capsys, command, cfg, "-q", "-j", "1", *extra)
    new = files_under(tmp_path) - before
    outside = [p for p in new if p.parts[:2] != ("work", "results")]
    assert outside == [], outside
    if rc == 0:  # accepted only if it wrote inside results/
        assert any(p.suffix == ".h5" for p in new)
    else:
        assert_one_line_error(rc, out, err, "name", "pass -o")
    assert not (tmp_path.parent / "evil.h5").exists()


@pytest.mark.parametrize("name", ["with space", "-dash", "ünï cödé", "a:b", "x" * 200])
def test_odd_but_harmless_names_stay_inside(capsys, name):
    cfg = write("odd.yaml", f"name: '{name}'\n" + "wait: [0]\nalpha: [0.5]\n" + GRID)
    before = files_under(Path("."))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    new = files_under(Path(".")) - before
    assert all(p.parts[0] == "results" for p in new), new
    assert Path("results", f"{name}.h5").is_file()
