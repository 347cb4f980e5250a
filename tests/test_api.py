"""The Python API (securetrack_cli / securetrack_cli.api): one argument shape everywhere,
results equal to what the CLI writes, the 0.1 call forms still working with a warning,
and the README's example executed as written."""
from __future__ import annotations

import inspect
import re
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.scenario.load import default_scenario, load_config, parse_config
from securetrack_cli.errors import UserError
from securetrack_cli.bound.reference import j_est_reference

from clikit import GRID, run, write
from records import assert_same

README = Path(__file__).resolve().parents[1] / "README.md"
TINY = {"name": "tiny", "wait": [0, 1], "alpha": [0.2, 0.8],
        "grid": {"p": {"start": 0.0, "stop": 1.0, "step": 0.5},
                 "q": {"start": 0.0, "stop": 1.0, "step": 0.5}},
        "simulation": {"runs": 6, "duration": 3.0}}
TINY_YAML = ("name: tiny\nwait: [0, 1]\nalpha: [0.2, 0.8]\n" + GRID
             + "simulation: {runs: 6, duration: 3.0}\n")


pytestmark = pytest.mark.usefixtures("isolated")


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


# --------------------------------------------------------------------------- shape


def test_one_argument_shape_everywhere():
    for fn in (st.j_est, st.j_est_grid):
        params = inspect.signature(fn).parameters
        positional = [n for n, p in params.items()
                      if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        keyword = [n for n, p in params.items() if p.kind == p.KEYWORD_ONLY]
        assert positional == ["p", "q"], fn
        assert keyword[:5] == ["alpha", "wait", "scenario", "tol", "max_iter"], fn
    for fn in (st.run_sweep, st.run_simulation):
        params = inspect.signature(fn).parameters
        assert list(params)[0] == "scenario"
        assert all(p.kind == p.KEYWORD_ONLY for n, p in params.items() if n != "scenario")
    sim = [n for n, p in inspect.signature(st.run_simulation).parameters.items()
           if p.kind == p.KEYWORD_ONLY]
    assert sim.index("alpha") + 1 == sim.index("wait")
    # exported names resolve, and dir() lists them
    for name in st.__all__:
        assert getattr(st, name) is not None
    assert {"j_est", "run_sweep", "read_simulate", "load_scenario"} <= set(dir(st))
    with pytest.raises(AttributeError):
        st.no_such_name  # noqa: B018


def test_alpha_and_wait_are_keyword_only_and_required():
    with pytest.raises(TypeError, match="keyword-only"):
        st.j_est_grid([0.0], [1.0], 0.2, 0)
    with pytest.raises(TypeError, match="required"):
        st.j_est_grid([0.0], [1.0], alpha=0.2)
    with pytest.raises(TypeError, match="required"):
        st.j_est(0.0, 1.0, wait=0)


# --------------------------------------------------------------------------- scenarios


def test_load_scenario_from_none_dict_path_and_scenario():
    assert st.load_scenario() == default_scenario()
    assert st.load_scenario(None) == default_scenario()
    from_dict = st.load_scenario(TINY)
    assert from_dict == parse_config(TINY)
    path = write("tiny.yaml", TINY_YAML)
    assert st.load_scenario(path) == load_config(path) == from_dict
    assert st.load_scenario(str(path)) == from_dict
    assert st.load_scenario(from_dict) is from_dict


@pytest.mark.parametrize("bad, fragment", [
    ({"name": "x", "noise": {"camera": -1.0}}, "noise.camera"),
    ({"nmae": "x"}, "unknown key"),
    ("missing.yaml", "missing.yaml: no such file"),
    (3.5, "expected None, a Scenario, a mapping or a file path"),
])
def test_load_scenario_errors_are_user_errors(bad, fragment):
    with pytest.raises(UserError, match=re.escape(fragment)):
        st.load_scenario(bad)


# --------------------------------------------------------------------------- the bound


@pytest.mark.parametrize("p, q, alpha, wait", [(0.0, 1.0, 0.2, 0), (0.3, 0.6, 0.5, 1),
                                               (1.0, 0.0, 0.4, 2)])
def test_j_est_agrees_with_the_plain_reference(p, q, alpha, wait):
    want = j_est_reference(default_scenario().system(), p, q, alpha, wait)
    assert st.j_est(p, q, alpha=alpha, wait=wait) == pytest.approx(want, rel=1e-7)


def test_scenario_forms_change_the_physics():
    """A dict, a file and bare matrices give the plain reference's J for *their* noise."""
    noisy = {"name": "noisy", "noise": {"camera": 9.0}}
    prob = parse_config(noisy).system()
    want = j_est_reference(prob, 1.0, 0.0, 0.3, 1)
    assert st.j_est(1.0, 0.0, alpha=0.3, wait=1, scenario=noisy) == pytest.approx(want, rel=1e-7)
    path = write("noisy.yaml", "name: noisy\nnoise: {camera: 9.0}\n")
    assert st.j_est(1.0, 0.0, alpha=0.3, wait=1, scenario=path) == pytest.approx(want, rel=1e-7)
    assert st.j_est(1.0, 0.0, alpha=0.3, wait=1, scenario=prob) == pytest.approx(want, rel=1e-7)
    assert st.j_est(1.0, 0.0, alpha=0.3, wait=1) < want  # camera noise 4 < 9


def test_j_est_grid_is_j_est_at_every_cell_and_p_major():
    p, q = np.array([0.0, 0.25, 1.0]), np.array([0.1, 0.9])
    grid = st.j_est_grid(p, q, alpha=0.4, wait=1)
    assert grid.shape == (3, 2)
    for i in range(3):
        for k in range(2):
            want = j_est_reference(default_scenario().system(), p[i], q[k], 0.4, 1)
            assert grid[i, k] == pytest.approx(want, rel=1e-7)
    assert np.isnan(st.j_est_grid([0.0], [0.0], alpha=0.1, wait=0)[0, 0])
    assert st.j_est(0.0, 1.0, alpha=1.0, wait=0) == np.inf  # GPS always jammed


def test_tol_defaults_to_the_scenarios_solver_tol():
    loose = {"name": "loose", "solver": {"tol": 1.0e-3}}
    a = st.j_est(0.3, 0.6, alpha=0.5, wait=1, scenario=loose)
    b = st.j_est(0.3, 0.6, alpha=0.5, wait=1, scenario=loose, tol=1e-12)
    # the solver converges quadratically: tol 1e-3 stops 2e-8 (relative) short of the
    # fixed point, the default tol 1e-9 within 1e-13; so a run that ignored solver.tol
    # would land within 1e-11 of b
    assert 1e-11 < abs(a / b - 1) < 1e-3
    assert st.j_est(0.3, 0.6, alpha=0.5, wait=1, tol=1e-12) == pytest.approx(b, rel=1e-10)


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(alpha=1.5, wait=0), "alpha: must be in [0, 1], got 1.5"),
    (dict(alpha="high", wait=0), "alpha: must be a number, got string 'high'"),
    (dict(alpha=0.2, wait=-1), "wait: must be an integer >= 0, got -1"),
    (dict(alpha=0.2, wait=1.5), "wait: must be an integer, got 1.5"),
    (dict(alpha=0.2, wait=True), "wait: must be an integer, got boolean"),
])
def test_bad_alpha_wait(kwargs, fragment):
    with pytest.raises(UserError, match=re.escape(fragment)):
        st.j_est(0.0, 1.0, **kwargs)


def test_bad_p_q():
    with pytest.raises(UserError, match="p: every value must be in"):
        st.j_est_grid([1.5], [0.5], alpha=0.2, wait=0)
    with pytest.raises(UserError, match="q: must be a 1-D"):
        st.j_est_grid([0.5], [[0.5]], alpha=0.2, wait=0)


def test_the_old_call_forms_still_work_with_a_deprecation_warning():
    prob = parse_config({"name": "noisy", "noise": {"camera": 9.0}}).system()
    new = st.j_est(0.3, 0.6, alpha=0.5, wait=1, scenario=prob)
    with pytest.warns(DeprecationWarning, match="alpha=, wait=, scenario="):
        assert st.j_est(0.3, 0.6, 0.5, 1, prob) == new
    with pytest.warns(DeprecationWarning):
        assert st.j_est(0.3, 0.6, 0.5, 1, problem=prob) == new
    with pytest.warns(DeprecationWarning):
        assert st.j_est(0.3, 0.6, 0.5, 1) == st.j_est(0.3, 0.6, alpha=0.5, wait=1)
    g = np.array([0.0, 0.5, 1.0])
    with pytest.warns(DeprecationWarning, match="j_est_grid"):
        old = st.j_est_grid(prob, 1, 0.5, g, g)
    assert _same(old, st.j_est_grid(g, g, alpha=0.5, wait=1, scenario=prob))
    with pytest.warns(DeprecationWarning), pytest.raises(TypeError, match="multiple values"):
        st.j_est(0.3, 0.6, 0.5, 1, alpha=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the keyword forms never warn
        st.j_est(0.3, 0.6, alpha=0.5, wait=1)
        st.j_est_grid(g, g, alpha=0.5, wait=1)


# --------------------------------------------------------------------------- sweep / simulate


def test_run_sweep_equals_the_cli_file_and_saves_the_same_file(capsys):
    rc, _, err = run(capsys, "sweep", write("tiny.yaml", TINY_YAML), "-q", "-j", "1",
                     "--no-cache", "-o", "cli.h5")
    assert rc == 0, err
    mine = st.run_sweep(TINY)
    theirs = st.read_sweep("cli.h5")
    for name in ("alpha", "wait", "p", "q", "J", "p_star", "q_star", "J_star"):
        assert _same(getattr(mine, name), getattr(theirs, name)), name
    assert (mine.tol, mine.max_iter) == (theirs.tol, theirs.max_iter)
    assert mine.info.path is None
    for attr in ("config_yaml", "config_sha256", "physics_sha256", "version"):
        assert getattr(mine.info, attr) == getattr(theirs.info, attr), attr
    # the optimum of each slice is the grid's argmin, by an independent reading of J
    for i in range(2):
        for k in range(2):
            j = mine.J[i, k]
            ip, iq = np.unravel_index(np.nanargmin(j), j.shape)
            assert mine.J_star[i, k] == pytest.approx(j[ip, iq], rel=1e-7)
    saved = st.save(mine, "api.h5")
    assert saved == Path("api.h5")
    rc, out, err = run(capsys, "show", "api.h5", "--check")
    assert rc == 0, err
    with h5py.File("api.h5", "r") as a, h5py.File("cli.h5", "r") as b:
        names = []
        a.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert names and all(_same(a[n][()], b[n][()]) for n in names)
        assert set(a.attrs) == set(b.attrs)


def test_run_sweep_uses_a_cache_directory_when_asked():
    first = st.run_sweep(TINY, cache="cache")
    assert len(list(Path("cache").rglob("*.npy"))) == 4
    calls = []
    again = st.run_sweep(TINY, cache="cache", progress=lambda d, t: calls.append((d, t)))
    assert calls == [(4, 4)]  # all four slices came from the cache
    assert _same(again.J, first.J)
    st.run_sweep(TINY)
    assert not Path("results").exists()  # no cache by default: nothing written


def test_run_simulation_equals_the_cli_file(capsys):
    rc, _, err = run(capsys, "simulate", write("tiny.yaml", TINY_YAML), "--policy", "gps",
                     "--policy", "p=0.3,q=0.7", "--alpha", "0.8", "--wait", "1", "-q",
                     "-j", "1", "-o", "cli.h5")
    assert rc == 0, err
    mine = st.run_simulation(TINY, policies=["gps", "p=0.3,q=0.7"], alpha=0.8, wait=1)
    theirs = st.read_simulate("cli.h5")
    assert (mine.alpha, mine.wait, mine.runs, mine.steps, mine.seed, mine.plant) == \
        (theirs.alpha, theirs.wait, theirs.runs, theirs.steps, theirs.seed, theirs.plant)
    assert list(mine.policies) == list(theirs.policies) == ["gps", "p=0.3,q=0.7"]
    assert_same(mine.policies, theirs.policies)
    assert mine.info.config_sha256 == theirs.info.config_sha256
    assert repr(st.summarize(mine)) == repr(st.summarize(theirs))  # NaN-aware
    st.save(mine, "api.h5")
    assert_same(st.read_simulate("api.h5"), mine, skip=("path", "groups"))


def test_run_simulation_optimal_from_a_sweep_in_memory_and_policy_mappings():
    sweep = st.run_sweep(TINY)
    sim = st.run_simulation(TINY, policies={"best": "optimal", "mine": (0.5, 0.5)},
                            alpha=0.8, wait=0, sweep=sweep, runs=3)
    best = sim.policies["best"]
    assert (best.p, best.q) == (sweep.p_star[0, 1], sweep.q_star[0, 1])
    assert best.J_bound == pytest.approx(sweep.J_star[0, 1], rel=1e-9)
    assert (sim.policies["mine"].p, sim.policies["mine"].q) == (0.5, 0.5)
    assert sim.runs == 3 and sim.policies["mine"].cost.shape == (3,)
    # defaults: the scenario's simulation.alpha / simulation.wait
    default = st.run_simulation(TINY, policies=["camera"])
    assert (default.alpha, default.wait) == (0.2, 0)
    with pytest.raises(UserError, match="<run_sweep result>: holds no slice for alpha = 0.5"):
        st.run_simulation(TINY, policies=["optimal"], alpha=0.5, sweep=sweep)


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(policies=["bogus"]), "policy 'bogus': unknown policy"),
    (dict(policies={"x": (0.0, 0.0)}), "p = q = 0"),
    (dict(policies=[]), "none given"),
    (dict(alpha=1.2), "alpha: must be in [0, 1], got 1.2"),
    (dict(runs=0), "runs: must be an integer >= 1, got 0"),
])
def test_run_simulation_errors(kwargs, fragment):
    with pytest.raises(UserError, match=re.escape(fragment)):
        st.run_simulation(TINY, **kwargs)


def test_save_refuses_other_objects():
    with pytest.raises(TypeError, match="SweepData, OptimizeData, SimulateData, DetectData"):
        st.save({"J": 1}, "x.h5")
    assert not Path("x.h5").exists()


# --------------------------------------------------------------------------- README


def readme_block(heading: str) -> str:
    """The first ```python block after the heading ``## heading`` of the README or, for a
    section the README links to, of a page in docs/."""
    pages = [README, *sorted((README.parent / "docs").glob("*.md"))]
    text = next((t for t in (p.read_text(encoding="utf-8") for p in pages if p.exists())
                 if f"\n## {heading}\n" in t), "")
    start = text.index(f"\n## {heading}\n")
    m = re.compile(r"```python\n(.*?)```", re.S).search(text, start)
    nxt = text.find("\n## ", start + 1)
    assert m and (nxt == -1 or m.start() < nxt), f"no python block under '## {heading}'"
    return m.group(1)


@pytest.mark.skipif(not README.exists(), reason="README.md not beside the tests")
def test_the_readme_python_api_example_runs(tmp_path, capsys):
    code = readme_block("Python API")
    exec(compile(code, str(README) + ":Python API", "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert out.strip(), "the example prints its results"


@pytest.mark.skipif(not README.exists(), reason="README.md not beside the tests")
def test_the_readme_python_api_example_prints_independent_numbers(tmp_path, capsys,
                                                                  monkeypatch):
    """What the example prints, against numbers computed another way: the plain reference
    of tests/plain_general.py (no code of the package) at its policies, and
    scipy.linalg.solve_discrete_are where the camera measures at every step (D = 0, p = 1,
    q = 0: eq. (22) is then the Riccati equation of one Kalman filter)."""
    import scipy.linalg

    import plain_general as plain
    from securetrack_cli.model.system import EstimationProblem

    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "readme"}
    capsys.readouterr()
    exec(compile(readme_block("Python API"), str(README) + ":Python API", "exec"), ns)
    lines = capsys.readouterr().out.strip().splitlines()
    paper = EstimationProblem.paper()
    sensors = [(paper.c, paper.v_gps, "loss"), (paper.c, paper.v_camera, "none")]

    def ref(p, q, alpha, wait):
        return plain.j_bound(paper.a, paper.w, sensors, [0, wait],
                             np.array([[1 - p, p], [q, 1 - q]]), alpha)

    all_gps = ref(0.0, 1.0, 0.2, 0)
    assert float(lines[0]) == pytest.approx(all_gps, rel=1e-8)
    assert round(all_gps, 4) == 24.2226  # the value the README's comment gives
    p_star, q_star, j_star = (float(v) for v in re.findall(r"[-+\d.eE]+", lines[1])[:3])
    assert j_star == pytest.approx(ref(p_star, q_star, 0.4, 1), rel=1e-8)
    rows = {row["policy"]: row for row in st.summarize(ns["sim"])}
    dare = scipy.linalg.solve_discrete_are(paper.a.T, paper.c.T, paper.w, paper.v_camera)
    assert rows["camera"]["J_bound"] == pytest.approx(np.trace(dare), rel=1e-8)
    opt = rows["optimal"]
    assert opt["J_bound"] == pytest.approx(ref(opt["p"], opt["q"], 0.25, 0), rel=1e-8)
    printed = {line.split()[0]: line.split() for line in lines if line.split()[0] in rows}
    for name, row in rows.items():
        assert float(printed[name][-1]) == round(row["J_bound"], 2), name
