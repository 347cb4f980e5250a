"""Files read back what was written: for every kind of result file, the object a workflow
returns, saved and read again, equals it field by field (every array, every attribute,
the provenance), so a script that reads a file sees what the command computed."""
from __future__ import annotations

import copy

import h5py
import numpy as np
import pytest

import securetrack_cli as st
from records import assert_same, differences

GRID = {"p": {"start": 0.0, "stop": 1.0, "step": 0.25},
        "q": {"start": 0.0, "stop": 1.0, "step": 0.25}}
#: The paper's physics on a coarse grid, with every optional part of /simulate in play:
#: a time-varying attacker (alpha_true), the adaptive policy (its estimate and policy), a
#: spoof with a detector and a reaction (statistic, alarms, figures, the spoof's offset).
SCENARIO = {
    "name": "round-trip", "wait": [0, 1], "alpha": [0.1, 0.4, 0.7], "grid": GRID,
    "simulation": {
        "runs": 4, "duration": 6.0,
        "attack_schedule": [{"from": 0.0, "alpha": 0.2}, {"from": 3.0, "alpha": 0.6}],
        "spoof": {"sensor": "gps", "kind": "ramp", "states": ["x"], "start": 2.0,
                  "rate": [0.5]},
        "detector": {"type": "chi2", "sensors": ["gps"], "on_alarm": "switch", "hold": 1.0},
    },
}
#: Only the file's own path and group list are new once the result is written.
NEW_ON_DISK = ("path", "groups")


def _back(data, path):
    """The object read from ``path`` after ``st.save(data, path)``."""
    st.save(data, path)
    reader = {st.SweepData: st.read_sweep, st.OptimizeData: st.read_optimize,
              st.SimulateData: st.read_simulate, st.DetectData: st.read_detect,
              st.StudyData: st.read_study, st.GameData: st.read_game,
              st.StealthData: st.read_stealth}[type(data)]
    return reader(path)


def test_the_comparison_sees_a_difference():
    """The field-by-field comparison the tests below rely on can fail."""
    a = st.SimulateData(None, 0.2, 0, 1, 1, 0, "linear", 0.1, np.zeros(2), np.zeros((2, 3)))
    b = st.SimulateData(None, 0.2, 0, 1, 1, 0, "linear", 0.1, np.array([0.0, np.nan]),
                        np.zeros((2, 3)))
    assert differences(a, b) == [".time: values differ"]
    assert differences(b, b) == []


def test_sweep(tmp_path):
    data = st.run_sweep(SCENARIO)
    assert_same(_back(data, tmp_path / "s.h5"), data, skip=NEW_ON_DISK)


def test_optimize_with_its_robust_policies(tmp_path):
    data = st.run_optimize(SCENARIO, robust="0.2:0.5")
    assert data.robust is not None and data.boundaries["alpha"].size >= 1
    back = _back(data, tmp_path / "o.h5")
    assert_same(back, data, skip=NEW_ON_DISK)
    np.testing.assert_array_equal(back.p_star, data.policy[..., 0, 1])


def test_optimize_with_its_reach_limited_policies(tmp_path):
    scenario = {"name": "round-trip-reach", "wait": [1], "alpha": [0.2, 0.6], "grid": GRID,
                "simulation": {"runs": 3, "duration": 1.0, "detector": {"type": "chi2"},
                               "spoof": {"sensor": "gps", "kind": "stealthy", "level": 0.05}}}
    data = st.run_optimize(scenario, reach_limit=0.5)
    assert data.reach_limited is not None and data.reach_limited.attrs["unbounded"] == ""
    assert_same(_back(data, tmp_path / "o.h5"), data, skip=NEW_ON_DISK)


def test_simulate_with_its_defences_and_detector(tmp_path):
    data = st.run_simulation(SCENARIO, policies=["adaptive", "gps", "p=0.3,q=0.6"],
                             alpha=0.4, wait=1)
    assert data.alpha_true is not None and data.spoof_offset is not None
    assert data.policies["adaptive"].adaptive is not None
    assert all(run.detection is not None for run in data.policies.values())
    assert all(run.spoof_effect is not None for run in data.policies.values())
    back = _back(data, tmp_path / "sim.h5")
    assert_same(back, data, skip=NEW_ON_DISK)
    assert list(back.policies) == list(data.policies)  # in the order flown
    unnamed = []  # netCDF readers see every axis by name: each is a dimension scale
    with h5py.File(tmp_path / "sim.h5", "r") as f:
        f["simulate"].visititems(lambda name, obj: unnamed.extend(
            f"{name}[{k}]" for k in range(getattr(obj, "ndim", 0))
            if obj.attrs.get("CLASS") != b"DIMENSION_SCALE" and not len(obj.dims[k])))
        assert [c.decode() for c in f["simulate/adaptive/coordinate"][()]] == ["p", "q"]
    assert unnamed == []


def test_detect(tmp_path):
    scenario = {**SCENARIO, "simulation": {**SCENARIO["simulation"], "detector": {
        **SCENARIO["simulation"]["detector"], "on_alarm": "none"}}}
    data = st.run_detect(scenario, policies=["gps", "camera"], alpha=0.4, wait=0)
    assert_same(_back(data, tmp_path / "d.h5"), data, skip=NEW_ON_DISK)
    # the camera alone flies no gps after the start: not tested (NaN), not P = 0
    assert np.all(np.isfinite(data.p_detect[0])) and np.all(np.isnan(data.p_detect[1]))
    assert np.all(np.isnan(data.roc["p_detect"][1]))


def test_study_with_its_monte_carlo(tmp_path):
    study = {"name": "round-trip-study", "wait": [0], "alpha": [0.2], "grid": GRID,
             "simulation": {"runs": 2, "duration": 2.0},
             "study": {"noise.gps": {"scale": [1.0, 3.0]}, "model.sample_time": [0.1]}}
    data = st.run_study(study, simulate=2)
    assert data.shape == (2, 1) and data.simulation is not None
    assert data.break_even["value"].size >= 1
    assert_same(_back(data, tmp_path / "study.h5"), data, skip=NEW_ON_DISK)


@pytest.mark.parametrize("budget, family", [(0.3, "bursty"), ([0.2, 0.4], "bernoulli")],
                         ids=["one budget", "budget sweep"])
def test_game(tmp_path, budget, family):
    """/game, with one budget (its datasets one entry per D) and a budget sweep (the
    leading axis budget); a scalar plant keeps it quick."""
    scenario = {"name": "game", "plant": {"A": [[1.2]], "B": [[1.0]]},
                "sensors": [{"name": "s1", "measured": "all", "noise": 1.0, "jam": "loss"},
                            {"name": "s2", "measured": ["x1"], "noise": 4.0}],
                "wait": [1], "alpha": [0.3],
                "attack": {"strategic": {"budget": budget, "family": family,
                                         **({"correlation": [0.2, 0.6]}
                                            if family == "bursty" else {})}}}
    data = st.run_game(scenario)
    assert data.budget_sweep == isinstance(budget, list)
    assert_same(_back(data, tmp_path / "g.h5"), data, skip=NEW_ON_DISK)


def test_stealth_with_its_frontier(tmp_path):
    constant = copy.deepcopy(SCENARIO)   # the reach is for a constant alpha
    del constant["simulation"]["attack_schedule"]
    data = st.stealthy_reach(constant, policies=["gps", "camera"], level=0.02, frontier=True,
                             reach_limit=5.0, cache=False)
    assert data.frontier is not None and data.frontier.chosen >= 0
    assert_same(_back(data, tmp_path / "st.h5"), data, skip=NEW_ON_DISK)


def test_one_open_reads_every_group(tmp_path):
    """A file holding several groups (written by hand here) reads back whole in one open,
    each group as its own reader gives it."""
    from securetrack_cli.store import simulate as simulate_layout
    from securetrack_cli.store import sweep as sweep_layout
    from securetrack_cli.store.common import atomic_h5
    from securetrack_cli.store.files import read_file

    sweep = st.run_sweep(SCENARIO)
    sim = st.run_simulation(SCENARIO, policies=["gps"], runs=2)
    path = tmp_path / "both.h5"
    with atomic_h5(path, sweep.info) as f:
        sweep_layout.write(f, sweep)
        simulate_layout.write(f, sim)
    found = read_file(path, check=True)
    assert found.info.groups == ("sweep", "simulate")
    assert_same(found.sweep, sweep, skip=NEW_ON_DISK)
    assert_same(found.simulate, sim, skip=NEW_ON_DISK + ("info",))
    with h5py.File(path) as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    assert len(found.checked) == len(names)


def test_save_refuses_what_it_cannot_write(tmp_path):
    with pytest.raises(TypeError, match="SweepData, OptimizeData, SimulateData, DetectData, "
                                        "StudyData, GameData"):
        st.save({"J": 1}, tmp_path / "x.h5")
    assert not list(tmp_path.iterdir())
