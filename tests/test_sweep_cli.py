"""End-to-end tests of `securetrack sweep`, `show` and `validate`.

Grids are tiny (wait [0], a few alphas, p/q step 0.5) so each sweep takes a fraction of a
second whatever the speed of bound.py; the interrupt/concurrency tests slow every slice
down with a sleep (a wrapper script around the CLI) instead of relying on a big grid.
"""
from __future__ import annotations

import shutil
import signal
import subprocess
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
from securetrack_cli.scenario.load import with_updates
import pytest
import yaml

from securetrack_cli.scenario.load import default_scenario, load_config, parse_config
from securetrack_cli.store.cache import CACHE_ENV, SliceCache

from clikit import (GRID, TINY, assert_one_line_error, clean_j, computed, entries, finish,
                    read_j, run, run_gated_sweeps, same, spawn, spawn_slow_workers, temps,
                    wait_for, write)

TINY3 = "name: tiny\nwait: [0]\nalpha: [0.0, 0.25, 0.5]\n" + GRID


pytestmark = pytest.mark.usefixtures("isolated")


# --------------------------------------------------------------------------- output file


def test_sweep_writes_documented_layout(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    path = Path("results/tiny.h5")  # default: results/<name>.h5 relative to the cwd
    assert path.is_file()
    assert temps(Path("results")) == []
    scenario = load_config(cfg)
    with h5py.File(path, "r") as f:
        a = f.attrs
        assert isinstance(a["securetrack_version"], str) and a["securetrack_version"]
        datetime.fromisoformat(a["created"])  # ISO 8601
        resolved = parse_config(yaml.safe_load(a["config"]), "attr")
        assert resolved == scenario
        assert a["config_sha256"] == scenario.config_sha256()
        g = f["sweep"]
        np.testing.assert_array_equal(g["alpha"][()], [0.0, 0.5])
        assert g["wait"].dtype.kind == "i"
        np.testing.assert_array_equal(g["wait"][()], [0])
        np.testing.assert_array_equal(g["p"][()], [0.0, 0.5, 1.0])
        np.testing.assert_array_equal(g["q"][()], [0.0, 0.5, 1.0])
        J = g["J"]
        assert J.shape == (1, 2, 3, 3) and J.dtype == np.float64
        for dim, name in enumerate(("wait", "alpha", "p", "q")):
            assert h5py.h5ds.is_scale(g[name].id)
            assert len(J.dims[dim]) == 1 and J.dims[dim][0].name == f"/sweep/{name}"
        j = J[()]
        assert np.isnan(j[:, :, 0, 0]).all()  # p = q = 0: no policy
        rest = j.copy()
        rest[:, :, 0, 0] = 0.0
        assert not np.isnan(rest).any()
        assert (rest[np.isfinite(rest)] >= 0).all()
        for name in ("p_star", "q_star", "J_star"):
            assert g[name].shape == (1, 2) and g[name].dtype == np.float64
            assert g[name].dims[0][0].name == "/sweep/wait"
            assert g[name].dims[1][0].name == "/sweep/alpha"
        for k in range(2):
            s = j[0, k]
            jstar = g["J_star"][0, k]
            assert jstar == np.min(s[np.isfinite(s)])
            ip = list(g["p"][()]).index(g["p_star"][0, k])
            iq = list(g["q"][()]).index(g["q_star"][0, k])
            assert s[ip, iq] == jstar


def test_h5dump_reads_the_file(capsys):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    h5dump = shutil.which("h5dump")
    if h5dump is None:
        pytest.skip("h5dump is not installed")
    res = subprocess.run([h5dump, "-H", "results/tiny.h5"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "DATASET \"J\"" in res.stdout


def test_sweep_prints_optima_table(capsys):
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY3), "-j", "1")
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ["D", "alpha", "p*", "q*", "J*"]
    with h5py.File("results/tiny.h5", "r") as f:
        alpha = f["sweep/alpha"][()]
        ps, qs, js = (f[f"sweep/{n}"][()] for n in ("p_star", "q_star", "J_star"))
    rows = [line.split() for line in lines[1:-1]]
    assert rows, out
    for row in rows:
        k = int(np.flatnonzero(np.isclose(alpha, float(row[1])))[0])
        assert row[0] == "0"
        assert float(row[2]) == ps[0, k] and float(row[3]) == qs[0, k]
        assert float(row[4]) == pytest.approx(js[0, k], rel=1e-5)
    assert rows[-1][1] == "0.500"  # the last alpha is always listed
    assert lines[-1].startswith("wrote results/tiny.h5")
    assert "3 computed, 0 from cache" in lines[-1]


def test_default_scenario_when_no_config(capsys, monkeypatch):
    """No CONFIG: the built-in paper scenario (its sweep is faked here: it is big)."""
    import securetrack_cli.workflows.sweep as sweep_mod

    seen = []
    real = sweep_mod.run_sweep

    def fake(scenario, **kw):
        seen.append(scenario)
        small = with_updates(scenario, wait=(0,), alpha=(0.5,), p=(0.0, 1.0), q=(0.0, 1.0))
        return real(small, **kw)

    monkeypatch.setattr(sweep_mod, "run_sweep", fake)
    rc, out, err = run(capsys, "sweep", "-q", "--no-cache", "-j", "1")
    assert rc == 0, err
    assert seen == [default_scenario()]
    assert Path("results/paper-fig2.h5").is_file()


# --------------------------------------------------------------------------- cache


def test_rerun_is_all_from_cache(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, out1, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert "2 computed, 0 from cache" in out1
    j1 = read_j("results/tiny.h5")
    assert len(entries(Path("results/.cache"))) == 2
    rc, out2, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert "all from cache" in out2 and "computed" not in out2
    assert same(read_j("results/tiny.h5"), j1)


def test_extending_alpha_computes_only_new_slices(capsys):
    rc, _, err = run(capsys, "sweep", write("a.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    j2 = read_j("results/tiny.h5")
    cfg3 = write("b.yaml", TINY3)
    rc, out, err = run(capsys, "sweep", cfg3, "-q", "-j", "1")
    assert rc == 0, err
    assert "1 computed, 2 from cache" in out
    j3 = read_j("results/tiny.h5")
    assert same(j3[:, [0, 2]], j2)
    assert same(j3, clean_j(capsys, cfg3))
    assert len(entries(Path("results/.cache"))) == 3


def test_force_recomputes_and_refreshes(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    j1 = read_j("results/tiny.h5")
    victim = entries(Path("results/.cache"))[0]
    victim.write_bytes(victim.read_bytes()[:40])  # damaged; --force must not even read it
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--force")
    assert rc == 0, err
    assert "2 computed, 0 from cache" in out
    assert "warning" not in err
    assert same(read_j("results/tiny.h5"), j1)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")  # the entry was refreshed
    assert rc == 0 and "all from cache" in out and "warning" not in err


def test_no_cache_neither_reads_nor_writes(capsys):
    cfg = write("tiny.yaml", TINY)
    for _ in range(2):
        rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache")
        assert rc == 0, err
        assert "2 computed, 0 from cache" in out
    assert not Path("results/.cache").exists()
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache", "--cache-dir", "cc")
    assert rc == 0, err
    assert not Path("cc").exists()
    # and it does not read a populated cache either
    rc, _, _ = run(capsys, "sweep", cfg, "-q", "-j", "1")
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--no-cache")
    assert rc == 0 and "2 computed, 0 from cache" in out


def test_cache_location_option_env_default(capsys, monkeypatch):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--cache-dir", "opt")
    assert rc == 0, err
    assert len(entries(Path("opt"))) == 2 and not Path("results/.cache").exists()
    monkeypatch.setenv(CACHE_ENV, str(Path("env").resolve()))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert len(entries(Path("env"))) == 2 and "2 computed" in out
    assert not Path("results/.cache").exists()
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--cache-dir", "opt")
    assert rc == 0 and "all from cache" in out  # the option wins over the environment
    monkeypatch.delenv(CACHE_ENV)
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0 and "2 computed" in out
    assert len(entries(Path("results/.cache"))) == 2


@pytest.mark.parametrize("damage,cache", [("truncate", "results/.cache"),
                                           ("flip", "cache[bold]")])  # no rich markup
def test_damaged_cache_entry_is_reported_and_recomputed(capsys, damage, cache):
    cfg = write("tiny.yaml", TINY)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--cache-dir", cache)
    assert rc == 0, err
    victim = entries(Path(cache))[1]
    blob = bytearray(victim.read_bytes())
    if damage == "truncate":
        blob = blob[: len(blob) - 20]
    else:
        blob[len(blob) - 30] ^= 0x10
    victim.write_bytes(bytes(blob))
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "--cache-dir", cache)
    assert rc == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, err
    assert str(victim) in warnings[0] and "damaged" in warnings[0]
    assert "1 computed, 1 from cache" in out
    assert same(read_j("results/tiny.h5"), clean_j(capsys, cfg))
    assert SliceCache(Path(cache)).get(victim.stem) is not None  # repaired


def test_results_do_not_depend_on_jobs(capsys):
    cfg = write("four.yaml", "name: four\nwait: [0, 1]\nalpha: [0.0, 0.5]\n" + GRID)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "--no-cache", "-j", "1", "-o", "j1.h5")
    assert rc == 0, err
    rc, _, err = run(capsys, "sweep", cfg, "-q", "--no-cache", "-j", "2", "-o", "j2.h5")
    assert rc == 0, err
    j1, j2 = read_j("j1.h5"), read_j("j2.h5")
    assert j1.shape == (2, 2, 3, 3)
    assert same(j1, j2)
    with h5py.File("j1.h5", "r") as a, h5py.File("j2.h5", "r") as b:
        for name in ("p_star", "q_star", "J_star"):
            assert same(a[f"sweep/{name}"][()], b[f"sweep/{name}"][()])


# --------------------------------------------------------------------------- interruption


MANY = "name: many\nwait: [0]\nalpha: {start: 0.0, stop: 1.0, step: 0.1}\n" + GRID


@pytest.mark.slow
def test_sigkill_then_resume_matches_uninterrupted_run(capsys):
    cache = Path("results/.cache")
    # a pre-existing good file at the output path
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", "name: many\nwait: [0]\n"
                                            "alpha: [0.0]\n" + GRID), "-q", "-j", "1")
    assert rc == 0, err
    good = Path("results/many.h5").read_bytes()
    for entry in entries(cache):
        entry.unlink()
    cfg = write("many.yaml", MANY)
    proc = spawn("sweep", cfg, "-q", "-j", "1", sleep=0.25)
    try:
        wait_for(lambda: len(entries(cache)) >= 3 or proc.poll() is not None,
                 what="three cached slices")
        assert proc.poll() is None, "the sweep finished before it could be killed"
        proc.kill()  # SIGKILL
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = len(entries(cache))
    assert 3 <= done < 11
    assert Path("results/many.h5").read_bytes() == good  # not replaced by a partial file
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert f"{11 - done} computed, {done} from cache" in out
    assert same(read_j("results/many.h5"), clean_j(capsys, cfg))
    assert Path("results/many.h5").read_bytes() != good
    assert temps(Path("results")) == []


@pytest.mark.parametrize("jobs,sleep", [(["-j", "1"], 0.25), ([], 0.08)],
                         ids=["j1", "default-jobs-here"])
def test_sigint_exits_130_and_keeps_finished_slices(capsys, jobs, sleep):
    """Ctrl-C mid-sweep: exit 130, one line, the finished slices kept and a resume
    computes only the rest. With -j 1, and with the default -j on a small sweep, which
    computes its first slices in this process (0.08 s a slice: the workers' start would
    not pay off; the test holds whether or not the run has gone on to workers)."""
    cache = Path("results/.cache")
    cfg = write("many.yaml", MANY.replace("step: 0.1}", "step: 0.05}"))  # 21 slices: margin under load
    proc = spawn_slow_workers("sweep", cfg, "-q", *jobs, sleep=sleep)
    try:
        wait_for(lambda: len(entries(cache)) >= 2 or proc.poll() is not None,
                 what="two cached slices")
        assert proc.poll() is None, "the sweep finished before it could be interrupted"
        kept = len(entries(cache))
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted"), err
    assert "Traceback" not in err
    done = len(entries(cache))
    assert kept <= done < 21
    assert not Path("results/many.h5").exists()
    assert temps(Path("results")) == []
    rc, out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert f"{21 - done} computed, {done} from cache" in out
    assert same(read_j("results/many.h5"), clean_j(capsys, cfg))


def test_two_concurrent_sweeps_share_the_cache(capsys):
    """Two sweeps of one config started together; each slice waits for a gate that opens
    only once both are inside a slice, so they overlap by construction and share the grid."""
    cfg = write("six.yaml", "name: six\nwait: [0]\nalpha: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]\n"
                + GRID)
    results = run_gated_sweeps(cfg, {"a": [], "b": []})
    for rc, out, err in results:
        assert rc == 0, err
        assert "warning" not in err
    (_, out_a, _), (_, out_b, _) = results
    assert computed(out_a) >= 1 and computed(out_b) >= 1, (out_a, out_b)
    assert computed(out_a) + computed(out_b) == 6, (out_a, out_b)
    ja, jb = read_j("a.h5"), read_j("b.h5")
    assert same(ja, jb)
    assert same(ja, clean_j(capsys, cfg))
    assert len(entries(Path("results/.cache"))) == 6
    assert temps(Path(".")) == []


# --------------------------------------------------------------------------- bad input


SPD_BAD = "name: t\nnoise: {process: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, -1]}\n"
UNOBS = ("name: t\nmeasured: [x, y, z, vx, vy, vz, roll, pitch, roll_rate, pitch_rate]\n")
BIG = ("name: t\nwait: [0, 1]\nalpha: {start: 0.0, stop: 1.0, step: 0.0001}\ngrid:\n"
       "  p: {start: 0.0, stop: 1.0, step: 0.001}\n  q: {start: 0.0, stop: 1.0, step: 0.001}\n")
PWN = "name: !!python/object/apply:os.system ['touch PWNED']\n"

BAD_CONFIGS = {
    "yaml-syntax": ("name: [unclosed\n", "YAML syntax error"),
    "empty-file": ("", "empty"),
    "top-level-list": ("- a\n- b\n", "top level must be a mapping"),
    "unknown-key": ("name: t\nalpah: [0.5]\n", "unknown key 'alpah' (did you mean 'alpha'?)"),
    "wrong-type": ("name: t\nsolver: {tol: abc}\n", "solver.tol: must be a number"),
    "alpha-range": ("name: t\nalpha: [0.0, 1.5]\n", "alpha[1]: must be in [0, 1]"),
    "step-zero": ("name: t\nalpha: {start: 0.0, stop: 1.0, step: 0}\n", "alpha.step: must be > 0"),
    "step-negative": ("name: t\ngrid: {p: {start: 0.0, stop: 1.0, step: -0.5}}\n",
                      "grid.p.step: must be > 0"),
    "empty-range": ("name: t\nalpha: {start: 0.5, stop: 0.2, step: 0.1}\n", "range is empty"),
    "D-negative": ("name: t\nwait: [-1]\n", "wait[0]: D must be a non-negative integer"),
    "D-fraction": ("name: t\nwait: [0.5]\n", "wait[0]: D must be a non-negative integer"),
    "non-spd": (SPD_BAD, "noise.process: must be symmetric positive definite"),
    "wrong-size": ("name: t\nnoise: {process: [[1.0, 0.0], [0.0, 1.0]]}\n",
                   "noise.process: must be 12 x 12"),
    "unknown-state": ("name: t\nmeasured: [x, yy]\n", "measured[1]: unknown state 'yy'"),
    "unobservable": (UNOBS, "measured: (A, C) is unobservable in yaw, yaw_rate"),
    "too-large": (BIG, "too large for memory"),
    "python-tag": (PWN, "!!python/object/apply:os.system' is not allowed"),
}


def assert_nothing_written() -> None:
    assert [p for p in Path(".").rglob("*.h5")] == []
    assert entries(Path("results/.cache")) == []
    assert temps(Path(".")) == []


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
@pytest.mark.parametrize("command", ["sweep", "validate"])
def test_bad_config_is_one_line_exit_2(capsys, case, command):
    text, fragment = BAD_CONFIGS[case]
    cfg = write("bad.yaml", text)
    rc, out, err = run(capsys, command, cfg, *(["-q", "-j", "1"] if command == "sweep" else []))
    line = assert_one_line_error(rc, out, err, "bad.yaml", fragment)
    assert line.startswith("error: bad.yaml: ")
    assert_nothing_written()
    assert not Path("PWNED").exists()
    assert not Path("results").exists()


def test_missing_config(capsys):
    rc, out, err = run(capsys, "sweep", "nope.yaml", "-q")
    assert_one_line_error(rc, out, err, "nope.yaml", "no such file")
    assert_nothing_written()


def test_directory_as_config(capsys):
    Path("cfgdir").mkdir()
    rc, out, err = run(capsys, "sweep", "cfgdir", "-q")
    assert_one_line_error(rc, out, err, "cfgdir", "is a directory")
    assert_nothing_written()


def test_python_tag_refused_in_a_real_process():
    cfg = write("bad.yaml", PWN)
    rc, out, err = finish(spawn("sweep", cfg, "-q"))
    assert_one_line_error(rc, out, err, "bad.yaml", "not allowed")
    assert not Path("PWNED").exists()
    assert_nothing_written()


@pytest.mark.parametrize("jobs", ["0", "-5"])
def test_bad_jobs(capsys, jobs):
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "--jobs", jobs)
    assert_one_line_error(rc, out, err, "--jobs: must be", f"got {jobs}")
    assert_nothing_written()


def test_output_is_a_directory(capsys):
    Path("outdir").mkdir()
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1", "-o", "outdir")
    assert_one_line_error(rc, out, err, "outdir", "is a directory")
    assert_nothing_written()  # refused before the sweep: not even the cache was written


def test_output_directory_cannot_be_created(capsys):
    Path("plain").write_text("a regular file")
    rc, out, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1",
                       "-o", "plain/sub/out.h5")
    assert_one_line_error(rc, out, err, "plain", "cannot create output directory")
    assert_nothing_written()
    assert Path("plain").read_text() == "a regular file"


@pytest.mark.parametrize("args", [["sweep", "--bogus"], ["sweep", "tiny.yaml", "-j", "abc"],
                                  ["show"], ["frobnicate"]])
def test_usage_errors_exit_2(capsys, args):
    write("tiny.yaml", TINY)
    rc, out, err = run(capsys, *args)
    assert rc == 2, err
    assert "internal error" not in err and "Traceback" not in err
    assert_nothing_written()


# --------------------------------------------------------------------------- show


def test_show_summarises_a_sweep(capsys):
    cfg = write("tiny.yaml", TINY3)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    rc, out, err = run(capsys, "show", "results/tiny.h5")
    assert rc == 0, err
    with h5py.File("results/tiny.h5", "r") as f:
        attrs = dict(f.attrs)
        ps, qs, js = (f[f"sweep/{n}"][()] for n in ("p_star", "q_star", "J_star"))
    assert "scenario   tiny" in out
    assert f"securetrack {attrs['securetrack_version']}" in out
    assert f"created    {attrs['created']}" in out
    assert attrs["config_sha256"] in out
    assert "D [0], 3 alpha [0, 0.5], p 3 x q 3 (27 points" in out
    table = [line.split() for line in out.splitlines() if line.startswith("    0 ")]
    assert table and table[-1][1] == "0.500"
    for row in table:
        k = [0.0, 0.25, 0.5].index(float(row[1]))
        assert (float(row[2]), float(row[3])) == (ps[0, k], qs[0, k])
        assert float(row[4]) == pytest.approx(js[0, k], rel=1e-5)
    assert "checksums" not in out
    rc, out, err = run(capsys, "show", "results/tiny.h5", "--check")
    assert rc == 0, err
    assert "checksums  ok (8 datasets)" in out


def test_show_missing_file(capsys):
    rc, out, err = run(capsys, "show", "nothere.h5")
    assert_one_line_error(rc, out, err, "nothere.h5", "no such file")


def test_show_non_hdf5(capsys):
    write("notes.h5", "just text\n" * 100)
    rc, out, err = run(capsys, "show", "notes.h5", "--check")
    assert_one_line_error(rc, out, err, "notes.h5", "not an HDF5 file")


def test_show_foreign_hdf5(capsys):
    with h5py.File("foreign.h5", "w") as f:
        f.create_group("data")["x"] = np.arange(4.0)
        f.attrs["whatever"] = 1
    rc, out, err = run(capsys, "show", "foreign.h5")
    assert_one_line_error(rc, out, err, "foreign.h5", "not a securetrack file")


def test_show_directory(capsys):
    Path("d.h5").mkdir()
    rc, out, err = run(capsys, "show", "d.h5")
    assert_one_line_error(rc, out, err, "d.h5", "is a directory")


def _flip_byte_in(path: Path, dataset: str) -> None:
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        if ds.chunks:
            info = ds.id.get_chunk_info(0)
            offset, size = info.byte_offset, info.size
        else:
            offset, size = ds.id.get_offset(), ds.id.get_storage_size()
    assert offset is not None and size > 0
    with open(path, "r+b") as fh:
        fh.seek(offset + size // 2)
        b = fh.read(1)
        fh.seek(offset + size // 2)
        fh.write(bytes([b[0] ^ 0x40]))


@pytest.mark.parametrize("dataset", ["sweep/J", "sweep/J_star"])
def test_show_check_detects_flipped_byte(capsys, dataset):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    path = Path("results/tiny.h5")
    _flip_byte_in(path, dataset)
    rc, out, err = run(capsys, "show", path, "--check")
    assert_one_line_error(rc, out, err, str(path), "/" + dataset)
    assert "checksums  ok" not in out


@pytest.mark.parametrize("config", ["name: [unclosed", "- a list"])
def test_show_damaged_config_attribute(capsys, config):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    with h5py.File("results/tiny.h5", "a") as f:
        f.attrs["config"] = config
    rc, out, err = run(capsys, "show", "results/tiny.h5")
    assert_one_line_error(rc, out, err, "results/tiny.h5", "'config' attribute")


def test_show_check_verifies_config_sha256(capsys):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY), "-q", "-j", "1")
    assert rc == 0, err
    with h5py.File("results/tiny.h5", "a") as f:
        text = f.attrs["config"]
        assert "mass: 0.468" in text
        f.attrs["config"] = text.replace("mass: 0.468", "mass: 0.469")
    rc, out, err = run(capsys, "show", "results/tiny.h5")
    assert rc == 0, err  # still readable without --check
    rc, out, err = run(capsys, "show", "results/tiny.h5", "--check")
    assert_one_line_error(rc, out, err, "results/tiny.h5", "config_sha256")


def test_validate_good_config(capsys):
    cfg = write("tiny.yaml", TINY)
    rc, out, err = run(capsys, "validate", cfg, "--full")
    assert rc == 0, err
    assert out.rstrip().splitlines()[-1] == "# tiny.yaml: ok (1 D x 2 alpha x 3 p x 3 q)"
    resolved = yaml.safe_load(out)  # the printed YAML is the resolved scenario
    assert parse_config(resolved, "printed") == load_config(cfg)
    assert not Path("results").exists()


def test_validate_missing_and_directory(capsys):
    rc, out, err = run(capsys, "validate", "gone.yaml")
    assert_one_line_error(rc, out, err, "gone.yaml", "no such file")
    Path("dir.yaml").mkdir()
    rc, out, err = run(capsys, "validate", "dir.yaml")
    assert_one_line_error(rc, out, err, "dir.yaml", "is a directory")


def test_long_error_message_is_not_wrapped(capsys):
    """Rich wraps at 80 columns by default; an error must stay one line."""
    name = "a-rather-long-config-file-name-" + "x" * 60 + ".yaml"
    write(name, "name: t\nnoise: {process: [[1.0, 0.0], [0.0, 1.0]]}\n")
    rc, out, err = run(capsys, "validate", name)
    line = assert_one_line_error(rc, out, err, name, "must be 12 x 12")
    assert len(line) > 100


def test_brackets_in_messages_are_printed(capsys):
    """Rich markup must not eat '[...]' in user-supplied paths."""
    name = "cfg[bold].yaml"
    rc, out, err = run(capsys, "validate", name)
    assert_one_line_error(rc, out, err, "cfg[bold].yaml: no such file")
