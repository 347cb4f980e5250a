"""Design studies: every study point is the optimize of the scenario edited by hand to that
value (bit for bit), a worse GPS never helps, the break-even values are roots (the regime
changes across them, checked by plain optimizes of hand-edited scenarios), a second run
computes nothing, a partial run is resumed from the cache, and a bad point is one line."""
from __future__ import annotations

import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.errors import UserError
from securetrack_cli.workflows.tasks import Progress

from clikit import assert_one_line_error, run, write

#: The paper's physics at two (D, alpha), the GPS noise scaled by 1, 2, 4.
BASE = {"name": "gps-study", "wait": [0, 1], "alpha": [0.2, 0.4]}
SCALES = [1.0, 2.0, 4.0]
STUDY = dict(BASE, study={"noise.gps": {"scale": SCALES}})


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("study-cache")


@pytest.fixture(scope="module")
def study(cache):
    tally = Progress()
    data = st.run_study(STUDY, cache=cache, progress=tally)
    return data, tally


def test_every_point_is_the_optimize_of_the_scenario_edited_by_hand(study):
    data, _ = study
    assert data.shape == (3,) and data.parameters == ("noise.gps",)
    k = 1  # noise.gps: 2.0 (the paper's 1.0 scaled by 2), computed afresh: no cache
    hand = st.run_optimize(dict(BASE, noise={"gps": 2.0}), cache=None)
    np.testing.assert_array_equal(data.J_star[k], hand.J_star)
    np.testing.assert_array_equal(data.p_star[k], hand.p_star)
    np.testing.assert_array_equal(data.q_star[k], hand.q_star)
    np.testing.assert_array_equal(data.regime[k], hand.regime)


def test_a_worse_gps_never_helps_and_the_all_gps_regime_shrinks(study):
    data, _ = study
    j = data.J_star
    assert np.all(np.diff(j, axis=0) >= -1e-9 * j[1:])
    all_gps = data.regime == 1
    assert all_gps[0].any() and not np.all(all_gps[-1])
    assert np.all(all_gps[1:] <= all_gps[:-1])  # once S1 is left, a worse S1 never returns


def test_the_break_even_values_are_roots(study):
    from securetrack_cli.policy.breakeven import CERT_STEP

    data, _ = study
    b = data.break_even
    rows = [r for r in range(len(b["value"])) if b["method"][r] == "derivative"]
    assert rows, "the paper's D = 0, alpha = 0.2 leaves all-GPS continuously"
    r = rows[0]
    value, wait, alpha = float(b["value"][r]), int(b["wait"][r]), float(b["alpha"][r])
    assert SCALES[int(b["point"][r])] < value < SCALES[int(b["point"][r]) + 1]
    # a plain optimize of the scenario edited by hand, one step of 1e-6 either side
    for step, want in ((-CERT_STEP, b["regime_below"][r]), (CERT_STEP, b["regime_above"][r])):
        one = st.run_optimize(dict(BASE, wait=[wait], alpha=[alpha],
                                   noise={"gps": value + step}), boundaries="bisection")
        assert int(one.regime[0, 0]) == int(want)
    assert {int(b["regime_below"][r]), int(b["regime_above"][r])} == {1, 3}


def test_a_second_run_computes_nothing_and_a_partial_one_is_resumed(study, cache, tmp_path):
    data, first = study
    again = Progress()
    same = st.run_study(STUDY, cache=cache, progress=again)
    assert again.computed == 0 and again.cached == first.total
    np.testing.assert_array_equal(same.J_star, data.J_star)
    # a study stopped after some tasks: what it finished is read, the rest computed
    part, rest = Progress(), Progress()
    small = dict(BASE, wait=[0], alpha=[0.2, 0.4])
    st.run_study(dict(small, study={"noise.gps": {"scale": [1.0, 3.0]}}), cache=tmp_path,
                 progress=part)
    st.run_study(dict(small, study={"noise.gps": {"scale": [1.0, 3.0, 5.0]}}),
                 cache=tmp_path, progress=rest)
    assert rest.cached >= part.total - 2 and 0 < rest.computed < rest.total


def test_the_file_reads_back_and_xarray_names_the_dimensions(study, tmp_path):
    from records import assert_same

    data, _ = study
    path = tmp_path / "study.h5"
    st.save(data, path)
    assert_same(st.read_study(path), data, skip=("path", "groups"))
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_dataset(path, group="study", engine="h5netcdf") as ds:
        assert ds["J_star"].dims == ("noise.gps", "wait", "alpha")
        np.testing.assert_array_equal(ds["noise.gps"].values, SCALES)
        np.testing.assert_array_equal(ds["J_star"].sel({"noise.gps": 2.0, "wait": 1}).values,
                                      data.J_star[1, 1])


def test_the_command_writes_shows_and_plots(isolated, capsys, cache, study):
    """The command on the fixture's study (its cache filled by ``study``) reads every task."""
    cfg = write("gps.yaml", "name: gps-study\nwait: [0, 1]\nalpha: [0.2, 0.4]\n"
                            "study:\n  noise.gps: {scale: [1, 2, 4]}\n")
    rc, out, err = run(capsys, "study", cfg, "-q", "-j", "1", "-o", "s.h5",
                       "--cache-dir", cache)
    assert rc == 0, err
    assert "all from cache" in out
    rc, out, err = run(capsys, "show", "s.h5")
    assert rc == 0 and "break-even" in out and "noise.gps = 2.49653" in out
    rc, out, err = run(capsys, "show", "s.h5", "--json")
    import json

    doc = json.loads(out)["study"]
    assert doc["parameters"] == ["noise.gps"] and doc["break_even"]
    rc, out, err = run(capsys, "plot", "s.h5", "-o", "figs")
    assert rc == 0 and "study-regime-noise-gps.png" in out and "study-break-even" in out


@pytest.mark.parametrize("section, words", [
    ({"noise.gps": [-1.0, 1.0]}, ("study point noise.gps = -1", "noise.gps")),
    ({"wait": [1, 2]}, ("study.wait", "not varied by a study")),
    ({"noise.gps": [2.0, 1.0]}, ("study.noise.gps", "strictly increasing")),
    ({"sensors.gps.noise": [1.0]}, ("study.sensors.gps.noise", "no `sensors` list")),
    ({"simulation.runs": [1.5]}, ("study.simulation.runs", "integers")),
])
def test_a_bad_study_is_one_line_before_any_work(isolated, capsys, section, words):
    import yaml

    cfg = write("bad.yaml", yaml.safe_dump(dict(BASE, study=section)))
    rc, out, err = run(capsys, "study", cfg, "-q", "-j", "1")
    assert_one_line_error(rc, out, err, *words)


def test_zip_pairs_equal_lengths_and_refuses_others():
    s = dict(BASE, wait=[0], alpha=[0.2],
             study={"noise.gps": [1.0, 2.0], "noise.camera": [4.0, 5.0]})
    data = st.run_study(s, paired=True)
    assert data.shape == (2,) and data.paired
    assert data.point_values(1) == {"noise.gps": 2.0, "noise.camera": 5.0}
    with pytest.raises(UserError, match="--zip pairs lists of equal length"):
        st.run_study(dict(s, study={"noise.gps": [1.0, 2.0], "noise.camera": [4.0]}),
                     paired=True)


def test_sweep_points_are_the_plain_sweep_of_the_hand_edited_scenario(tmp_path):
    from records import assert_same

    grid = {"p": {"start": 0.0, "stop": 1.0, "step": 0.25},
            "q": {"start": 0.0, "stop": 1.0, "step": 0.25}}
    base = dict(BASE, wait=[0], alpha=[0.2], grid=grid)
    data = st.run_study(dict(base, study={"noise.gps": [1.0, 3.0]}), sweep=True)
    hand = st.run_sweep(dict(base, noise={"gps": 3.0}))
    assert data.J.shape == (2, 1, 1, 5, 5)
    np.testing.assert_array_equal(data.J[1], hand.J)
    np.testing.assert_array_equal(data.J_star[1], hand.J_star)
    np.testing.assert_array_equal(data.p_star[1], hand.p_star)
    np.testing.assert_array_equal(data.q_star[1], hand.q_star)
    st.save(data, tmp_path / "sweep-study.h5")
    assert_same(st.read_study(tmp_path / "sweep-study.h5"), data, skip=("path", "groups"))


def test_validate_checks_every_study_point(isolated, capsys):
    cfg = write("bad.yaml", "name: b\nstudy:\n  noise.gps: [-1, 1]\n")
    rc, out, err = run(capsys, "validate", cfg)
    assert_one_line_error(rc, out, err, "bad.yaml: study point noise.gps = -1")
    cfg = write("good.yaml", "name: g\nstudy:\n  noise.gps: {scale: [1, 2]}\n")
    rc, out, err = run(capsys, "validate", cfg)
    assert rc == 0 and "study: optimize at 2 points" in out


def _twice(shared, x):
    return np.array([2.0 * x])


def _thrice(shared, x):
    return np.array([3.0 * x, shared])


def test_every_points_tasks_in_one_call_keep_their_own_function_and_check():
    """over_points runs the tasks a phase records for every point in one call of the
    engine; a task that names its own function and check is computed by them (the other
    by the phase's function), and each point's replay reads its own values."""
    import functools

    from securetrack_cli.workflows.study import over_points
    from securetrack_cli.workflows.tasks import Task, run_tasks

    def phase(plan, run):
        return run(_twice, [Task("a", f"{plan:064x}", (float(plan),)),
                            Task("b", f"{plan + 100:064x}", (float(plan),), func=_thrice,
                                 valid=lambda v: v.shape == (2,))])

    run = functools.partial(run_tasks, setup=lambda: (10.0, 20.0))
    found = over_points(phase, [1, 2], run, [(), ()])
    assert [{k: list(v) for k, v in f.items()} for f in found] == [
        {"a": [2.0], "b": [3.0, 10.0]}, {"a": [4.0], "b": [6.0, 20.0]}]
