"""End-to-end tests of `securetrack optimize` and of `show`/`plot` on optimize files.

Configs are tiny (wait [0], two or three alphas) and start from the own coarse grid or a
coarse sweep, so each run takes seconds; the interrupt test slows every slice down with a
sleep (a wrapper script) instead of relying on a big config.
"""
from __future__ import annotations

import signal
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from securetrack_cli.policy import box
from securetrack_cli.policy import regimes
from securetrack_cli.plots import optimize as plots
from securetrack_cli.bound.solve import j_est_points
from securetrack_cli.scenario.load import load_config, parse_config
from securetrack_cli.data.optimize import OPTIMUM_FIELDS, OptimizeData
from securetrack_cli.data.provenance import result_info
from securetrack_cli.store.files import read_optimize, save

from clikit import assert_one_line_error, entries, finish, run, spawn, temps, wait_for, write

#: no class change between its alphas (no bisection): seconds per run
FLAT = "name: flat\nwait: [0]\nalpha: [0.1, 0.2]\n"
#: one class change (all-GPS -> mixed -> periodic inside one alpha step)
CHANGE = "name: change\nwait: [0]\nalpha: [0.37, 0.39]\n"
SWEEP = ("name: coarse\nwait: [0]\nalpha: [0.2, 0.38]\n"
         "grid:\n  p: {start: 0.0, stop: 1.0, step: 0.1}\n  q: {start: 0.0, stop: 1.0, step: 0.1}\n")

SLOW_DRIVER = """\
import os, sys, time
from securetrack_cli.policy.evaluator import PolicyEvaluator
_inner = PolicyEvaluator.optimum
def _slow(*args, **kwargs):
    time.sleep(float(os.environ["ST_SLICE_SLEEP"]))
    return _inner(*args, **kwargs)
PolicyEvaluator.optimum = _slow
from securetrack_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""


pytestmark = pytest.mark.usefixtures("isolated")


def test_optimize_writes_documented_layout(capsys):
    cfg = write("flat.yaml", FLAT)
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1")
    assert rc == 0, err
    path = Path("results/flat-optimize.h5")
    assert path.is_file() and temps(Path("results")) == []
    scenario = load_config(cfg)
    with h5py.File(path, "r") as f:
        a = f.attrs
        assert a["securetrack_version"]
        datetime.fromisoformat(a["created"])
        assert parse_config(yaml.safe_load(a["config"]), "attr") == scenario
        assert a["config_sha256"] == scenario.config_sha256()
        assert a["physics_sha256"] == scenario.physics_sha256()
        g = f["optimize"]
        for name in ("wait", "alpha"):
            assert h5py.h5ds.is_scale(g[name].id)
        assert g["policy"].shape == (1, 2, 2, 2)
        for name, shape in (("J_star", (1, 2)), ("usage", (1, 2, 2)), ("p_star", (1, 2)),
                            ("q_star", (1, 2)), ("regime", (1, 2))):
            assert g[name].shape == shape
            assert g[name].dims[0][0].name == "/optimize/wait"
            assert g[name].dims[1][0].name == "/optimize/alpha"
        for name, ds in g.items():
            if isinstance(ds, h5py.Dataset):
                assert "sha256" in ds.attrs, name
        for name in ("alpha", "wait", "regime_below", "regime_above"):
            assert g["boundaries"][name].shape == (0,)
        codes = list(g.attrs["regime_codes"])
        labels = list(g.attrs["regime_labels"])
        assert dict(zip(codes, labels))[1].startswith("all-GPS")
    o = read_optimize(path)
    np.testing.assert_allclose(o.policy.sum(-1), 1.0)
    np.testing.assert_array_equal(o.p_star, o.policy[..., 0, 1])
    np.testing.assert_array_equal(o.q_star, o.policy[..., 1, 0])
    # low jamming: all-GPS, as the grid says; J* is the bound at the stored policy
    np.testing.assert_array_equal(o.p_star, [[0.0, 0.0]])
    np.testing.assert_array_equal(o.usage[..., 0], [[1.0, 1.0]])
    direct = j_est_points(scenario.system(), 0, 0.2, np.array([0.0]), np.array([1.0]))[0]
    assert o.J_star[0, 1] == pytest.approx(direct, rel=1e-9)
    assert o.attrs["start_grid"].startswith("own")


def test_rerun_is_served_from_the_cache_with_identical_numbers(capsys):
    cfg = write("flat.yaml", FLAT)
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "a.h5")
    assert rc == 0, err
    assert "2 computed, 0 from cache" in out
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "b.h5")
    assert rc == 0, err
    assert "all from cache" in out
    a, b = read_optimize("a.h5"), read_optimize("b.h5")
    for name in OPTIMUM_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "c.h5", "--no-cache")
    assert rc == 0 and "2 computed" in out
    np.testing.assert_array_equal(read_optimize("c.h5").J_star, a.J_star)


def test_class_change_is_bisected_and_shown(capsys):
    cfg = write("change.yaml", CHANGE)
    rc, out, err = run(capsys, "optimize", cfg, "-j", "1", "--boundaries", "bisection")
    assert rc == 0, err
    o = read_optimize("results/change-optimize.h5")
    b = o.boundaries
    # all-GPS (1) -> mixed (3) -> periodic (7), in order, each bracket at most 1e-6 wide
    assert list(b["regime_below"]) == [1, 3] and list(b["regime_above"]) == [3, 7]
    assert np.all(b["alpha_hi"] - b["alpha_lo"] <= 1e-6)
    assert 0.37 < b["alpha"][0] < b["alpha"][1] < 0.39
    assert b["alpha_hi"][0] <= b["alpha_lo"][1]
    # every optimum computed on the way agrees with the boundaries: its class is the one
    # of the segment it lies in, and J* grows with alpha through all of them
    smp = o.samples
    assert len(smp["alpha"]) >= 20
    segs = plots.regime_segments(o.alpha, o.regime[0], b["alpha"], b["regime_above"])
    for a, c in zip(smp["alpha"], smp["regime"]):
        inside = [code for lo, hi, code in segs if lo <= a <= hi]
        assert inside == [c], (a, c, segs)
    order = np.argsort(smp["alpha"])
    assert np.all(np.diff(smp["J_star"][order]) >= -1e-9)
    assert "boundary alpha = " in out and "all-GPS (p* = 0) -> mixed" in out
    rc, out, err = run(capsys, "show", "results/change-optimize.h5", "--check")
    assert rc == 0, err
    assert "2 boundaries" in out and "mixed -> periodic" in out and "checksums  ok" in out
    rc, out, err = run(capsys, "plot", "results/change-optimize.h5", "-o", "figs")
    assert rc == 0, err
    made = sorted(p.name for p in Path("figs").iterdir())
    assert made == ["optimize-fig2-D0.png", "optimize-regime-map.png"]
    # show --json: the same optima and boundaries as the file, machine-readable
    import json

    rc, out, err = run(capsys, "show", "results/change-optimize.h5", "--json")
    assert rc == 0, err
    doc = json.loads(out)["optimize"]
    assert [r["alpha"] for r in doc["boundaries"]] == list(b["alpha"])
    assert [r["J_star"] for r in doc["optima"]] == list(o.J_star.ravel())
    assert [r["p_star"] for r in doc["optima"]] == list(o.policy[..., 0, 1].ravel())
    # the default (exact roots) finds the same two changes inside the bisection's brackets
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "exact.h5")
    assert rc == 0, err
    e = read_optimize("exact.h5").boundaries
    assert list(e["regime_below"]) == [1, 3] and list(e["regime_above"]) == [3, 7]
    assert list(e["method"]) == ["derivative", "derivative"]
    assert np.all((b["alpha_lo"] - 1e-8 <= e["alpha"]) & (e["alpha"] <= b["alpha_hi"] + 1e-8))


def test_sweep_start_grid_and_its_checks(capsys):
    cfg = write("coarse.yaml", SWEEP)
    rc, _out, err = run(capsys, "sweep", cfg, "-q", "-j", "1")
    assert rc == 0, err
    # no CONFIG: the sweep's own scenario is used
    rc, out, err = run(capsys, "optimize", "--sweep", "results/coarse.h5", "-q", "-j", "1")
    assert rc == 0, err
    o = read_optimize("results/coarse-optimize.h5")
    assert o.attrs["start_grid"].startswith("sweep p-q grid 11 x 11")
    with h5py.File("results/coarse.h5", "r") as f:
        j_grid = f["sweep/J_star"][()]
        p_grid = f["sweep/p_star"][()]
    assert np.all(o.J_star <= j_grid * (1 + 1e-12))
    np.testing.assert_array_equal(o.x_grid[..., 0], p_grid)
    assert o.J_star[0, 1] < j_grid[0, 1] * (1 - 1e-7)  # alpha 0.38: the grid is coarse
    rc, out, err = run(capsys, "plot", "results/coarse-optimize.h5", "-o", "figs")
    assert rc == 0, err
    # another physics: refused, as simulate --sweep does
    other = write("other.yaml", SWEEP.replace("name: coarse", "name: other")
                  + "noise: {camera: 9.0}\n")
    rc, out, err = run(capsys, "optimize", other, "--sweep", "results/coarse.h5", "-q")
    assert_one_line_error(rc, out, err, "physics hashes differ")
    # an alpha the sweep does not hold
    more = write("more.yaml", SWEEP.replace("[0.2, 0.38]", "[0.2, 0.5]"))
    rc, out, err = run(capsys, "optimize", more, "--sweep", "results/coarse.h5", "-q")
    assert_one_line_error(rc, out, err, "holds no slice for alpha = 0.5")


@pytest.mark.parametrize("args, fragment", [
    (["--sweep", "missing.h5"], "missing.h5: no such file"),
    (["-j", "0"], "--jobs: must be a positive number of workers or -1 (all cores), got 0"),
    (["--backend", "nope"], "--backend 'nope'"),
    (["nope.yaml"], "nope.yaml"),
])
def test_bad_input_is_one_line_exit_2(capsys, args, fragment):
    rc, out, err = run(capsys, "optimize", *args)
    assert_one_line_error(rc, out, err, fragment)
    assert not Path("results/paper-fig2-optimize.h5").exists()


def test_sigint_exits_130_keeps_finished_slices_and_resumes(capsys):
    cfg = write("many.yaml", "name: many\nwait: [0]\nalpha: {start: 0.0, stop: 0.3, step: 0.02}\n")
    cache = Path("results/.cache")
    proc = spawn("optimize", cfg, "-q", "-j", "1", sleep=0.3, driver=SLOW_DRIVER)
    try:
        wait_for(lambda: len(entries(cache)) >= 2 or proc.poll() is not None,
                 timeout=120, what="two cached slices")
        assert proc.poll() is None, "finished before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted"), err
    done = len(entries(cache))
    assert 2 <= done < 16
    assert not Path("results/many-optimize.h5").exists() and temps(Path("results")) == []
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1")
    assert rc == 0, err
    assert f"{16 - done} computed, {done} from cache" in out


# --------------------------------------------------------------------------- N >= 3 files


def _synthetic_three_sensor_file(path: Path) -> None:
    """A /optimize group for 3 sensors (as the general kernel will write it)."""
    rng = np.random.default_rng(3)
    wait = np.array([0, 2])
    alpha = np.linspace(0.0, 1.0, 5)
    pol = rng.dirichlet(np.ones(3), size=(2, 5, 3))
    usage = regimes.sensor_usage(pol, [0, 1, 0])
    regime = np.full((2, 5), 7)
    regime[:, 3:] = 6
    d = 6
    arrays = dict(policy=pol, J_star=rng.random((2, 5)) + 10, usage=usage, regime=regime,
                  x=box.box_from_policy(pol), active=np.zeros((2, 5, d), np.int8),
                  multiplier=np.full((2, 5, d), np.nan), J_grid=np.full((2, 5), 11.0),
                  x_grid=np.zeros((2, 5, d)), gradient=np.full((2, 5, d + 1), np.nan))
    bounds = dict(wait=np.array([0, 2]), alpha=np.array([0.6, 0.61]),
                  alpha_lo=np.array([0.6, 0.61]), alpha_hi=np.array([0.6, 0.61]) + 5e-7,
                  regime_below=np.array([7, 7]), regime_above=np.array([6, 6]),
                  x_below=np.zeros((2, d)), x_above=np.zeros((2, d)),
                  J_below=np.ones(2), J_above=np.ones(2), method=np.array(["bisection"] * 2))
    samples = dict(wait=np.zeros(0, np.int64), alpha=np.zeros(0), J_star=np.zeros(0),
                   regime=np.zeros(0, np.int64), x=np.zeros((0, d)))
    cfg = load_config(write("tiny3.yaml", "name: three\n"))
    save(OptimizeData(info=result_info(cfg, "optimize"), wait=wait, alpha=alpha,
                      boundaries=bounds, samples=samples, regime_names=regimes.regime_names(3),
                      attrs={"start_grid": "27 starts (seed 12)"}, **arrays), path)


def test_three_sensor_file_round_trip_show_and_usage_plots(capsys):
    path = Path("three.h5")
    _synthetic_three_sensor_file(path)
    o = read_optimize(path)
    assert o.n_sensors == 3
    with pytest.raises(AttributeError, match="two sensors"):
        o.p_star
    assert o.regime_names[7] == "S1+S2+S3"
    rc, out, err = run(capsys, "show", path)
    assert rc == 0, err
    assert "3 sensors" in out and "use S3" in out and "S1+S2+S3 -> S2+S3" in out
    rc, out, err = run(capsys, "plot", path, "-o", "figs")
    assert rc == 0, err
    made = sorted(p.name for p in Path("figs").iterdir())
    assert made == ["optimize-regime-map.png", "optimize-usage-D0.png",
                    "optimize-usage-D2.png"]


def test_usage_figure_draws_every_sensor_share():
    alpha = np.linspace(0, 1, 4)
    usage = np.array([[1, 0, 0], [0.5, 0.25, 0.25], [0, 0.5, 0.5], [0, 0, 1.0]])
    fig = plots.fig_sensor_usage(alpha, usage, 1, boundaries=[0.4])
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    for s in range(3):
        np.testing.assert_array_equal(lines[f"S{s + 1}"].get_ydata(), usage[:, s])


def test_regime_map_segments_follow_the_exact_boundaries():
    alpha = np.linspace(0.3, 0.5, 3)  # 0.3, 0.4, 0.5
    segs = plots.regime_segments(alpha, [1, 7, 2], [0.376, 0.386, 0.448], [3, 7, 2])
    assert [c for *_, c in segs] == [1, 3, 7, 2]
    assert [s[1] for s in segs[:-1]] == [0.376, 0.386, 0.448]
    fig = plots.fig_optimize_regime_map(alpha, [0], np.array([[1, 7, 2]]),
                                        regimes.regime_names(2), 2, [0, 0, 0],
                                        [0.376, 0.386, 0.448], [3, 7, 2])
    gids = [p.get_gid() for p in fig.axes[0].patches]
    assert gids == ["regime-1", "regime-3", "regime-7", "regime-2"]


def test_search_methods_are_recorded_keyed_apart_and_checked(capsys):
    """The default refines by descent on the exact gradient with exact boundaries and the
    derivatives at every optimum; --search pattern --boundaries bisection is the pattern
    search; the two never share cache entries; the options are checked before any work."""
    cfg = write("flat.yaml", FLAT)
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "g.h5")
    assert rc == 0, err
    assert "2 computed" in out
    rc, out, err = run(capsys, "optimize", cfg, "-q", "-j", "1", "-o", "p.h5", "--search",
                       "pattern", "--boundaries", "bisection")
    assert rc == 0, err
    assert "2 computed, 0 from cache" in out  # other keys than the descent's
    g, p = read_optimize("g.h5"), read_optimize("p.h5")
    assert (g.attrs["search"], g.attrs["boundaries"]) == ("gradient", "exact")
    assert (p.attrs["search"], p.attrs["boundaries"]) == ("pattern", "bisection")
    np.testing.assert_allclose(g.J_star, p.J_star, rtol=1e-9)
    assert np.all(np.isfinite(g.gradient))
    assert np.all(np.isnan(p.gradient))  # not asked for: not computed
    rc, out, err = run(capsys, "optimize", cfg, "--search", "newton", "-o", "x.h5")
    assert_one_line_error(rc, out, err, "--search: must be one of auto, gradient, pattern, got string 'newton'")
    assert not Path("x.h5").exists()


NO_REGRET = """\
name: no-regret
plant:
  time: discrete
  states: [x, y]
  A: [[1.5, 0], [0, 0.5]]
  B: [[1], [1]]
sensors:
  - {name: gps, measured: [x], noise: 1.0, jam: loss}
  - {name: camera, measured: [y], noise: 1.0}
noise: {process: [1.0, 1.0], initial: [1.0, 1.0]}
wait: [0]
alpha: {start: 0.0, stop: 1.0, step: 0.5}
"""


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_robust_without_a_finite_regret_is_one_line_exit_2(capsys, jobs):
    """The camera reads only the stable state, so at alpha = 0.5 the unstable one is lost
    for every policy (the GPS alone needs alpha < 1 - 1 / 1.5^2): no regret exists over
    [0.5, 1], said in one line whether the robust tasks ran here or on workers beside the
    boundaries', and nothing is written."""
    cfg = write("nr.yaml", NO_REGRET)
    rc, out, err = run(capsys, "optimize", cfg, "--robust", "0.5:1", "-q", "-j", jobs)
    assert_one_line_error(rc, out, err, "robust policy for alpha in [0.5, 1], D = 0: no "
                          "policy has a finite J at alpha = 0.5: no regret exists")
    assert not Path("results/no-regret-optimize.h5").exists()
