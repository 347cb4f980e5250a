"""`securetrack plot`: reads sweep/simulate files (never recomputes), writes one image per figure."""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from securetrack_cli.plots.simulate import simulate_figures
from securetrack_cli.plots.sweep import sweep_figures
from securetrack_cli.policy.regimes import sweep_regimes
from securetrack_cli.data.provenance import result_info
from securetrack_cli.data.simulate import PolicyRun, SimulateData
from securetrack_cli.data.sweep import SweepData
from securetrack_cli.store import common as store
from securetrack_cli.store import simulate as simulate_layout
from securetrack_cli.store import sweep as sweep_layout
from securetrack_cli.store.files import read_simulate
from securetrack_cli.bound.solve import grid_optimum
from securetrack_cli.scenario.load import default_scenario

from clikit import run

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-"}
ALPHA = np.round(np.linspace(0.0, 0.5, 6), 10)
WAIT = np.array([0, 2])
P = np.linspace(0.0, 1.0, 5)
Q = np.linspace(0.0, 1.0, 5)
LABELS = ("optimal", "camera", "gps")


def _prov():
    return result_info(default_scenario(), "sweep")


def _sweep_arrays():
    """J from a formula whose optimum moves with alpha and D; +inf past a divergence
    line, NaN at p = q = 0 as in a real sweep; optima from bound.optimum."""
    pp, qq = np.meshgrid(P, Q, indexing="ij")
    J = np.empty((WAIT.size, ALPHA.size, P.size, Q.size))
    for i, d in enumerate(WAIT):
        for k, a in enumerate(ALPHA):
            j = 1.0 + (pp - 2 * a) ** 2 + (qq - (1 - a)) ** 2 + 0.1 * d * pp
            j[(pp < 0.3) & (a > 0.35)] = np.inf
            j[0, 0] = np.nan
            J[i, k] = j
    star = np.array([[grid_optimum(J[i, k], P, Q) for k in range(ALPHA.size)]
                     for i in range(WAIT.size)])
    return J, star[..., 0], star[..., 1], star[..., 2]


def _write_sweep(f):
    J, ps, qs, js = _sweep_arrays()
    sweep_layout.write(f, SweepData(_prov(), ALPHA, WAIT, P, Q, J, ps, qs, js, 1e-9, 1000))


def _write_sim(f, runs=4, steps=10):
    rng = np.random.default_rng(0)
    time = np.arange(steps + 1) * 0.1
    ang = np.linspace(0, 2 * np.pi, steps + 1)
    ref = np.stack([np.cos(ang), np.sin(ang), np.full_like(ang, 1.0)], axis=1)
    policies = {}
    for k, label in enumerate(LABELS):
        pos = ref[None] + 0.1 * (k + 1) * rng.standard_normal((runs, steps + 1, 3))
        err = np.linalg.norm(pos - ref[None], axis=2)
        policies[label] = PolicyRun(p=0.5, q=0.5, J_bound=[2.0, 3.0, np.inf][k], position=pos,
                                    error=err, trace_cov=2.0 + rng.random((runs, steps + 1)),
                                    sensor=np.ones((runs, steps), np.int8),
                                    attack=np.zeros((runs, steps), bool), cost=err.mean(axis=1))
    simulate_layout.write(f, SimulateData(_prov(), alpha=0.2, wait=0, runs=runs, steps=steps,
                                          seed=0, plant="linear", sample_time=0.1, time=time,
                                          reference=ref, policies=policies))


@pytest.fixture(autouse=True)
def _unwrapped_stderr(monkeypatch):
    """cli.err (rich) wraps at the terminal width (80 columns under pytest); the CLI
    prints each error as one message, which a long tmp path would otherwise split."""
    from securetrack_cli import cli

    monkeypatch.setattr(cli.err, "soft_wrap", True)


@pytest.fixture
def sweep_file(tmp_path):
    path = tmp_path / "sw.h5"
    with store.atomic_h5(path, _prov()) as f:
        _write_sweep(f)
    return path


@pytest.fixture
def sim_file(tmp_path):
    path = tmp_path / "sim.h5"
    with store.atomic_h5(path, _prov()) as f:
        _write_sim(f)
    return path


def _expected_sweep_names(alphas=None, paper_scale=False):
    s_J, ps, qs, js = _sweep_arrays()
    return sweep_figures(ALPHA, WAIT, P, Q, s_J, ps, qs, js, regime=sweep_regimes(ps, qs),
                         alphas=alphas, paper_scale=paper_scale)


def _run(capsys, *args):
    return run(capsys, "plot", *args)


def _check_image(path: Path, fmt: str):
    data = path.read_bytes()
    assert len(data) > 200, path
    if fmt == "svg":
        head = data[:400].decode("utf-8", "replace")
        assert head.startswith("<?xml") and "<svg" in data.decode("utf-8"), path
        assert data.rstrip().endswith(b"</svg>")
    else:
        assert data.startswith(MAGIC[fmt]), path
        if fmt == "pdf":
            assert data.rstrip().endswith(b"%%EOF")


# --------------------------------------------------------------------------- success
def test_sweep_default_dir_png(sweep_file, capsys):
    rc, out, err = _run(capsys, sweep_file)
    assert rc == 0, err
    directory = sweep_file.parent / "sw-plots"
    names = set(_expected_sweep_names())
    assert {"fig2-D0", "fig2-D2", "optimal-cost", "regime-map"} <= names
    assert any(n.startswith("heatmap-D2-alpha") for n in names)
    written = sorted(p.name for p in directory.iterdir())
    assert written == sorted(f"{n}.png" for n in names)  # nothing else (no temp files)
    assert out.splitlines() == [str(directory / f"{n}.png")
                                for n in _expected_sweep_names()]  # one path per line, in order
    for p in directory.iterdir():
        _check_image(p, "png")


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_simulate_formats(sim_file, tmp_path, capsys, fmt):
    outdir = tmp_path / "new" / "figs"  # created, parents too
    rc, out, err = _run(capsys, sim_file, "-o", outdir, "--format", fmt, "--dpi", 60)
    assert rc == 0, err
    names = ["trajectories", "tracking-error", "cost", "covariance"]
    assert out.splitlines() == [str(outdir / f"{n}.{fmt}") for n in names]
    assert sorted(p.name for p in outdir.iterdir()) == sorted(f"{n}.{fmt}" for n in names)
    for n in names:
        _check_image(outdir / f"{n}.{fmt}", fmt)


def test_simulate_figures_match_file(sim_file):
    """What is drawn comes from the file: the trajectories figure holds every policy."""
    s = read_simulate(sim_file)
    figs = simulate_figures(s.time, s.reference, s.policies, s.alpha, s.wait)
    top = figs["trajectories"].axes[1]
    labels = [ln.get_label() for ln in top.get_lines()]
    assert labels == ["reference", *LABELS]
    np.testing.assert_allclose(top.get_lines()[1].get_xdata(),
                               s.policies["optimal"].position[0, :, 0])


def test_dpi_changes_png_size(sweep_file, tmp_path, capsys):
    sizes = {}
    for dpi in (30, 60):
        d = tmp_path / f"d{dpi}"
        assert _run(capsys, sweep_file, "-o", d, "--dpi", dpi)[0] == 0
        with open(d / "optimal-cost.png", "rb") as fh:
            head = fh.read(24)
        sizes[dpi] = int.from_bytes(head[16:20], "big")  # IHDR width
    assert sizes[60] == pytest.approx(2 * sizes[30], abs=2)


def test_alpha_and_paper_scale(sweep_file, tmp_path, capsys):
    outdir = tmp_path / "o"
    rc, out, err = _run(capsys, sweep_file, "-o", outdir, "--alpha", "0.1", "--alpha", "0.4",
                        "--paper-scale", "--dpi", 40)
    assert rc == 0, err
    expected = _expected_sweep_names(alphas=[0.1, 0.4], paper_scale=True)
    heat = sorted(n for n in expected if n.startswith("heatmap"))
    assert heat == ["heatmap-D0-alpha0.10", "heatmap-D0-alpha0.40",
                    "heatmap-D2-alpha0.10", "heatmap-D2-alpha0.40"]
    assert sorted(p.stem for p in outdir.iterdir()) == sorted(expected)
    fig2 = expected["fig2-D0"]
    assert "J*/20" in [ln.get_label() for ln in fig2.axes[0].get_lines()]


def test_both_groups_in_one_file(tmp_path, capsys):
    path = tmp_path / "both.h5"
    with store.atomic_h5(path, _prov()) as f:
        _write_sweep(f)
        _write_sim(f)
    rc, out, err = _run(capsys, path, "--format", "pdf", "--dpi", 40)
    assert rc == 0, err
    stems = [Path(line).stem for line in out.splitlines()]
    assert stems == list(_expected_sweep_names()) + ["trajectories", "tracking-error", "cost",
                                                     "covariance"]


def test_existing_output_replaced(sweep_file, tmp_path, capsys):
    outdir = tmp_path / "o"
    outdir.mkdir()
    (outdir / "regime-map.png").write_bytes(b"old")
    assert _run(capsys, sweep_file, "-o", outdir, "--dpi", 40)[0] == 0
    _check_image(outdir / "regime-map.png", "png")


def test_never_recomputes(sweep_file, tmp_path, capsys, monkeypatch):
    import securetrack_cli.workflows.sweep as sweep_mod

    def boom(*a, **k):
        raise AssertionError("plot must not recompute")

    monkeypatch.setattr(sweep_mod, "run_sweep", boom)
    before = sweep_file.read_bytes()
    assert _run(capsys, sweep_file, "-o", tmp_path / "o", "--dpi", 40)[0] == 0
    assert sweep_file.read_bytes() == before


# --------------------------------------------------------------------------- errors
def _one_line_error(rc, out, err, *needles):
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for needle in needles:
        assert needle in lines[0], err


def test_missing_file(tmp_path, capsys):
    _one_line_error(*_run(capsys, tmp_path / "nope.h5"), "no such file")


def test_not_hdf5(tmp_path, capsys):
    path = tmp_path / "x.h5"
    path.write_text("hello")
    _one_line_error(*_run(capsys, path), "not an HDF5 file")


def test_hdf5_without_groups(tmp_path, capsys):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)
    _one_line_error(*_run(capsys, path), "not a securetrack file")
    assert not (tmp_path / "x-plots").exists()


def test_alpha_not_in_sweep(sweep_file, capsys):
    _one_line_error(*_run(capsys, sweep_file, "--alpha", "0.33"),
                    "alpha = 0.33 is not in the sweep", "nearest held value is 0.3")
    assert not (sweep_file.parent / "sw-plots").exists()


def test_alpha_on_simulate_only(sim_file, capsys):
    _one_line_error(*_run(capsys, sim_file, "--alpha", "0.2"), "no /sweep group")


@pytest.mark.parametrize("dpi", ["0", "-5"])
def test_bad_dpi(sweep_file, capsys, dpi):
    _one_line_error(*_run(capsys, sweep_file, "--dpi", dpi), "--dpi: must be an integer >= 1",
                    f"got {dpi}")


def test_bad_format(sweep_file, capsys):
    _one_line_error(*_run(capsys, sweep_file, "--format", "jpg"), "--format: must be one of png, pdf, svg",
                    "got string 'jpg'")
    assert not (sweep_file.parent / "sw-plots").exists()


def test_output_is_a_file(sweep_file, tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    _one_line_error(*_run(capsys, sweep_file, "-o", blocker), "not a directory")
    _one_line_error(*_run(capsys, sweep_file, "-o", blocker / "sub"),
                    "cannot create output directory")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions and a non-root user")
def test_output_not_writable(sweep_file, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _one_line_error(*_run(capsys, sweep_file, "-o", ro), "not writable")
        _one_line_error(*_run(capsys, sweep_file, "-o", ro / "sub"),
                        "cannot create output directory")
    finally:
        ro.chmod(0o755)


def test_damaged_dataset(sweep_file, capsys):
    with h5py.File(sweep_file, "r+") as f:
        f["sweep/J_star"][0, 0] = 123.0
    _one_line_error(*_run(capsys, sweep_file), "checksum mismatch")
