"""The scenario's own names: policy labels from the sensors' names (the paper's spellings
accepted), units on axes and J's unit, and where the vehicle starts
(``simulation.initial``)."""
from __future__ import annotations

import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.errors import UserError
from securetrack_cli.model.naming import PAPER_NAMES, Names
from securetrack_cli.scenario.load import default_scenario, parse_config
from securetrack_cli.workflows.simulate import policy_requests

PLANE = {
    "name": "plane",
    "plant": {"time": "continuous", "sample_time": 0.1,
              "states": ["north", "east", "v_north", "v_east"],
              "units": ["m", "m", "m/s", "m/s"],
              "A": [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]],
              "B": [[0, 0], [0, 0], [1, 0], [0, 1]]},
    "sensors": [{"name": "gps", "measured": ["north", "east"], "noise": 2.0, "jam": "loss"},
                {"name": "VO_cam", "measured": ["north", "east"], "noise": 4.0}],
    "noise": {"process": [1e-4, 1e-4, 1e-2, 1e-2], "initial": [1.0, 1.0, 0.01, 0.01]},
    "wait": [0], "alpha": [0.3],
    "grid": {"p": [0.0, 1.0], "q": [0.0, 1.0]},
    "simulation": {"reference": {"states": ["north", "east"], "center": [5.0, -2.0],
                                 "radius": 20.0, "period": 40.0},
                   "duration": 2.0, "runs": 2, "alpha": 0.3},
}


def _plane(**simulation):
    data = {**PLANE, "simulation": {**PLANE["simulation"], **simulation}}
    return parse_config(data, "plane")


def test_policies_are_named_by_the_sensors_and_the_paper_spellings_still_work():
    sensors = ("gps", "VO_cam")
    got = [(r.label, r.value) for r in policy_requests(
        ["gps", "vo_cam", "camera", "VO_CAM", "periodic"], sensors)]
    assert got == [("gps", (0.0, 1.0)), ("VO_cam", (1.0, 0.0)), ("VO_cam", (1.0, 0.0)),
                   ("VO_cam", (1.0, 0.0)), ("periodic", (1.0, 1.0))]
    # the paper's scenario keeps its labels
    assert [r.label for r in policy_requests(["optimal", "gps", "camera"])] == \
        ["optimal", "gps", "camera"]
    # a scenario whose S2 is called gps: its own names come first
    swapped = [(r.label, r.value) for r in policy_requests(["gps", "camera"], ("camera", "gps"))]
    assert swapped == [("gps", (1.0, 0.0)), ("camera", (0.0, 1.0))]
    with pytest.raises(UserError, match="unknown policy"):
        policy_requests(["uwb"], sensors)


def test_names_of_the_paper_and_of_a_plant():
    assert default_scenario().names() is PAPER_NAMES
    names = _plane().names()
    assert names.sensors == ("gps", "VO_cam") and names.vehicle == "" and not names.paper
    assert names.state_label(0) == "north [m]" and names.view_title() == "top view (north-east)"
    assert names.p_label() == "p (gps → VO_cam)"
    # J = tr(Pi) adds variances of metres and of metres per second
    assert names.j_unit() == "m² + (m/s)²"
    assert Names(sensors=("a", "b"), state_units=("m", ""), paper=False).j_unit() == \
        "mixed units"
    assert Names(sensors=("a", "b"), paper=False).j_unit() == ""
    assert PAPER_NAMES.p_label() == "p (GPS → camera)"
    assert PAPER_NAMES.regime_names()[1] == "all-GPS (p* = 0)"


def test_units_must_match_the_states():
    bad = {**PLANE, "plant": {**PLANE["plant"], "units": ["m", "m"]}}
    with pytest.raises(UserError, match="plant.units: must be a list of 4 units"):
        parse_config(bad, "plane")
    # units change no number: not in the physics hash
    plain = {**PLANE, "plant": {k: v for k, v in PLANE["plant"].items() if k != "units"}}
    assert parse_config(plain, "p").physics_sha256() == _plane().physics_sha256()


def test_simulation_initial_shifts_every_run_by_the_mean_start():
    """x(0) = mean + X0^(1/2) z0 with the same z0: the first positions differ from the
    origin's by exactly the mean (reference: the circle's first point, the one closest to
    the origin: c - r c / |c|)."""
    origin = st.run_simulation(_plane(), policies=["gps"])
    ref = st.run_simulation(_plane(initial="reference"), policies=["gps"])
    given = st.run_simulation(_plane(initial=[1.0, 2.0, 0.0, 0.0]), policies=["gps"])
    p0 = origin.policies["gps"].position[:, 0]
    c = np.array([5.0, -2.0])
    first = c - 20.0 * c / np.linalg.norm(c)
    np.testing.assert_allclose(ref.policies["gps"].position[:, 0] - p0, [first] * 2,
                               atol=1e-12)
    np.testing.assert_allclose(given.policies["gps"].position[:, 0] - p0,
                               [[1.0, 2.0]] * 2, atol=1e-12)
    # on the reference from the start, the start is no longer the largest error
    e = ref.policies["gps"].error
    assert e[:, 0].mean() < 0.2 * origin.policies["gps"].error[:, 0].mean()
    with pytest.raises(UserError, match="simulation.initial"):
        _plane(initial="somewhere")
    with pytest.raises(UserError, match="simulation.initial"):
        _plane(initial=[1.0, 2.0])


def test_the_papers_figures_keep_the_papers_words():
    """A file of the paper's scenario is drawn in the paper's words (plot reads the names
    from the file's recorded config)."""
    import matplotlib

    matplotlib.use("Agg")
    from securetrack_cli.cli.text import names_of_file
    from securetrack_cli.plots.simulate import fig_trajectories
    from securetrack_cli.plots.sweep import fig_optimal_policy, sweep_regime_names
    from securetrack_cli.data.provenance import result_info

    words = names_of_file(result_info(default_scenario(), "sweep"))
    assert words is PAPER_NAMES
    t = np.linspace(0.0, 1.0, 5)
    ref = np.stack([np.cos(t), np.sin(t), np.full(5, 30.0)], axis=1)
    fig = fig_trajectories(t, ref, {"optimal": ref, "gps": ref}, 0.2, 0, words)
    ax3, ax2 = fig.axes[:2]
    assert fig._suptitle.get_text().startswith("UAV trajectories")
    assert (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()) == ("x [m]", "y [m]", "z [m]")
    assert ax2.get_title() == "top view (x-y)"
    fig = fig_optimal_policy(np.array([0.0, 1.0]), [0, 1], [1, 0], [1.0, 2.0], 0, words=words)
    assert fig.axes[1].get_ylabel().endswith("[-]")
    assert sweep_regime_names(words)[1] == "all-GPS (p*=0)"


def test_regime_maps_end_at_alpha_0_and_1_and_keep_the_d_rows_apart():
    """alpha = 0.1, 0.3, 0.9: the last cell must not run past alpha = 1 (nor the first
    below 0); D = 0 and 2 are two bands with a gap, their ticks the computed D."""
    import matplotlib

    matplotlib.use("Agg")
    from securetrack_cli.plots.optimize import fig_optimize_regime_map
    from securetrack_cli.plots.sweep import SWEEP_REGIME_NAMES, fig_regime_map

    alpha, wait = np.array([0.1, 0.3, 0.9]), np.array([0, 2])
    regime = np.array([[1, 3, 2], [1, 1, 2]])
    for fig in (fig_regime_map(alpha, wait, regime, SWEEP_REGIME_NAMES),
                fig_optimize_regime_map(alpha, wait, regime, {1: "a", 2: "b", 3: "c"}, 2)):
        ax = fig.axes[0]
        lo, hi = ax.get_xlim()
        assert 0.0 <= lo and hi <= 1.0, (lo, hi)
        assert [t.get_text() for t in ax.get_yticklabels()] == ["0", "2"]
        gaps = [ln for ln in ax.get_lines() if ln.get_gid() == "row-gap"]
        assert len(gaps) == 1 and gaps[0].get_ydata()[0] == 0.5


def test_a_scenarios_sensor_policies_take_the_papers_colours():
    from securetrack_cli.plots.style import policy_colors

    paper = policy_colors(["optimal", "gps", "camera"])
    own = policy_colors(["optimal", "gps", "VO_cam"], ("gps", "VO_cam"))
    assert list(own.values()) == list(paper.values())
