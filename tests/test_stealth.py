"""The stealthy spoofer: the clairvoyant reach against a closed form, its soundness against
random stealthy attacks flown through simulate's own loop, the causal stealthy spoof's
alarm rate and deviation, spoof_effect against superposition, the trade-off's ordering on
the paper's scenario, and the one-line refusals."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sl
from scipy import stats

from securetrack_cli.errors import UserError
from securetrack_cli.simulation import detection
from securetrack_cli.simulation.inputs import SensorLayout, SimulationInputs, draw_runs
from securetrack_cli.simulation.montecarlo import mode_law, simulate_batch
from securetrack_cli.simulation.reach import (ModeRows, noncentrality, path_terms, policy_reach,
                                              reach_at)
from securetrack_cli.simulation.spoof import Integrity
from securetrack_cli.simulation.tracker import Tracker
from test_integrity import planar

LEVEL, FALSE_ALARM = 0.05, 0.01
STEALTHY = {"sensor": "gps", "kind": "stealthy", "level": LEVEL, "start": 1.0}
CHI2 = {"type": "chi2", "false_alarm": FALSE_ALARM}


def test_noncentrality_is_the_chi2_tail():
    for b in (1, 2, 12):
        lam = noncentrality(LEVEL, FALSE_ALARM, b)
        assert stats.ncx2.sf(stats.chi2.isf(FALSE_ALARM, b), b, lam) == pytest.approx(LEVEL)


def test_scalar_reach_is_the_geometric_series():
    """x+ = a x + b u + w, one spoofed, tested reading, always used (p = 0, no jamming), the
    filter at its steady gain: the deviation of an innovation shift v at step k is
    -a l (a^j - mu^j) v at k + 1 + j (mu = a - b K), so the reach tends to
    sqrt(lam S) a l (a / (1 - a) - mu / (1 - mu))."""
    a, b, w, r, q, rw = 0.9, 0.5, 0.2, 0.5, 1.0, 0.3
    s = sl.solve_discrete_are(np.array([[a]]), np.array([[b]]), np.array([[q]]),
                              np.array([[rw]]))[0, 0]
    k = b * s * a / (rw + b * b * s)
    pi = sl.solve_discrete_are(np.array([[a]]), np.array([[1.0]]), np.array([[w]]),
                               np.array([[r]]))[0, 0]
    big_s, gain = pi + r, pi / (pi + r)
    lam = noncentrality(0.02, FALSE_ALARM, 1)
    mu = a - b * k
    steps = 400
    rows = {1: ModeRows(np.eye(1), np.array([[r]]), np.array([0]), np.array([True]), lam)}
    terms = path_terms(np.array([[a]]), np.array([[b]]), np.array([[k]]), np.array([[w]]),
                       np.array([[pi]]), rows, np.ones((1, steps), int), np.ones(steps, bool), 1)
    reach = reach_at(terms, (0,), [5, steps])[0]
    j = np.arange(1, 5)
    assert reach[0] == pytest.approx(np.sqrt(lam * big_s) * a * gain *
                                     np.sum(np.abs(a ** j - mu ** j)), rel=1e-12)
    assert reach[1] == pytest.approx(np.sqrt(lam * big_s) * a * gain *
                                     (a / (1 - a) - mu / (1 - mu)), rel=1e-10)


@pytest.fixture(scope="module")
def flight():
    """The planar double integrator (GPS spoofed, GPS and camera tested) on a mixed policy."""
    scenario = planar(spoof=STEALTHY, detector=CHI2, duration=4.0, runs=24, alpha=0.2)
    inputs = SimulationInputs.from_scenario(scenario)
    tracker = Tracker.build(inputs)
    integ = Integrity.from_scenario(scenario, inputs)
    layout = SensorLayout.build(inputs.system, 0)
    draws = draw_runs(5, 24, range(24), inputs.A.shape[0], layout.b_max, inputs.steps)
    return scenario, inputs, tracker, integ, layout, draws


POLICY = (0.3, 0.5)


def _fly(flight, spoof):
    _, inputs, tracker, integ, layout, draws = flight
    return simulate_batch(inputs, tracker, POLICY, 0.2, 0, draws, layout=layout,
                          integrity=Integrity(spoof, integ.detector))


def _reach(flight):
    _, inputs, tracker, integ, _, _ = flight
    return policy_reach(inputs, tracker, POLICY, 0.2, 0, 5, 24, integ,
                        np.arange(inputs.steps + 1))


def test_no_random_stealthy_attack_exceeds_the_reach(flight):
    """Random directions and magnitudes, each step's noncentrality at most lam, flown by
    simulate's loop on the same mode paths: the deviation stays within each path's reach."""
    rng = np.random.default_rng(11)

    def push(k, z):
        d = rng.standard_normal(z.shape)
        d *= (rng.uniform(0, 1, (z.shape[0], 1)) ** 0.5) / np.linalg.norm(d, axis=1,
                                                                          keepdims=True)
        return np.where(np.any(z != 0, axis=1, keepdims=True), d, 0.0)

    spoof = dataclasses.replace(flight[3].spoof, push=push)
    dev = np.linalg.norm(_fly(flight, spoof)["spoof_effect"], axis=2)
    reach = _reach(flight)
    assert dev.max() > 0.05 * reach.max()          # the attacks did move the vehicle
    assert np.all(dev <= reach * (1 + 1e-9) + 1e-9)


@pytest.mark.parametrize("kind", ["bias", "ramp"])
def test_a_bias_or_ramp_scaled_to_the_level_stays_within_the_reach(flight, kind):
    """A bias or ramp scaled so that its shift's noncentrality on the GPS steps (where the
    spoofed rows are all the tested rows) peaks at lam, flown by simulate's loop."""
    _, inputs, tracker, integ, layout, draws = flight
    unit = dataclasses.replace(integ.spoof, kind=kind, bias=np.array([1.0, -0.5]),
                               rate=np.array([0.3, 0.4]))
    res = _fly(flight, unit)
    resp = detection.spoof_response(inputs, tracker, res["sensor"].astype(np.int64), layout,
                                    Integrity(unit, integ.detector))
    gps = res["sensor"] == 1
    lam = noncentrality(LEVEL, FALSE_ALARM, 2)
    scale = np.sqrt(lam / resp["lam"][gps].max())
    scaled = dataclasses.replace(unit, bias=unit.bias * scale, rate=unit.rate * scale)
    dev = np.linalg.norm(_fly(flight, scaled)["spoof_effect"], axis=2)
    reach = _reach(flight)
    assert dev.max() > 0.01 * reach.max()
    assert np.all(dev <= reach * (1 + 1e-9) + 1e-9)


def test_the_stealthy_spoof_alarms_at_its_level_and_stays_within_the_reach(flight):
    _, inputs, _, integ, layout, _ = flight
    res = _fly(flight, integ.spoof)
    dev = np.linalg.norm(res["spoof_effect"], axis=2)
    reach = _reach(flight)
    assert np.all(dev <= reach * (1 + 1e-9) + 1e-9)
    assert dev[:, -1].mean() > 0.5 * reach[:, -1].mean()   # it pushes where it counts
    # the spoofed steps where the GPS (all the tested rows) measures: alarms at the level
    on = integ.spoof.active(inputs.steps)[None, :] & (res["sensor"] == 1)
    n = int(on.sum())
    rate = res["alarm"][on].mean()
    assert abs(rate - LEVEL) < 4 * np.sqrt(LEVEL * (1 - LEVEL) / n), (rate, n)


def test_spoof_effect_is_the_spoofs_own_response(flight):
    """A bias on the linear plant: spoofed minus unspoofed is the noise-free response of
    superposition (detect's own computation along the same modes)."""
    scenario, inputs, tracker, integ, layout, draws = flight
    bias = dataclasses.replace(integ.spoof, kind="bias", bias=np.array([1.0, -2.0]))
    res = _fly(flight, bias)
    resp = detection.spoof_response(inputs, tracker, res["sensor"].astype(np.int64), layout,
                                    Integrity(bias, integ.detector))
    np.testing.assert_allclose(np.linalg.norm(res["spoof_effect"], axis=2),
                               resp["deviation"], atol=1e-9)


def test_mode_law_is_the_chain_stationary(flight):
    _, inputs, *_ = flight
    law = mode_law(inputs.system, np.array([[0.7, 0.3], [0.5, 0.5]]), 0.2, 0)
    # GPS clear, GPS jammed, camera: pi_gps = q / (p + q) = 0.625, split by alpha
    np.testing.assert_allclose(law, [0.0, 0.625 * 0.8, 0.625 * 0.2, 0.375], atol=1e-12)


def test_more_camera_less_reach_on_the_paper_scenario():
    """On a short flight of the paper's scenario: the all-camera policy's reach is the
    grid's least and all-GPS's (never jammed away at alpha 0.2) the largest; the frontier
    runs from the jamming-optimal policy to the camera; a limit picks the least J within."""
    import securetrack_cli as st
    from securetrack_cli.scenario.load import default_scenario

    paper = default_scenario().to_dict()
    paper["simulation"].update(duration=5.0, runs=3, detector=CHI2, spoof={
        "sensor": "gps", "kind": "stealthy", "level": 0.02})
    data = st.stealthy_reach(paper, policies=["gps", "camera"], frontier=True,
                             reach_limit=1.0, cache=False)
    fr = data.frontier
    camera = np.flatnonzero((fr.p == 1) & (fr.q == 0))[0]
    gps = np.flatnonzero((fr.p == 0) & (fr.q == 1))[0]
    assert fr.reach_steady[camera] == fr.reach_steady.min()
    assert fr.reach_steady[gps] == fr.reach_steady.max()
    assert data.reach_steady[0] > 100 * data.reach_steady[1]
    assert fr.J[fr.pareto[0]] == fr.J.min()
    ok = fr.reach_steady <= 1.0
    assert fr.reach_steady[fr.chosen] <= 1.0 and fr.J[fr.chosen] == fr.J[ok].min()


@pytest.mark.parametrize("sim, words", [
    ({"spoof": {"sensor": "gps", "kind": "stealthy"}}, "needs 'level'"),
    ({"spoof": dict(STEALTHY, level=0.005), "detector": CHI2}, "is not above"),
    ({"spoof": STEALTHY, "detector": dict(CHI2, sensors=["camera"])}, "is not tested"),
])
def test_stealthy_keys_are_one_line_errors(sim, words):
    with pytest.raises(UserError) as exc:
        planar(**sim)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_the_reach_is_infinite_where_the_spoofed_rows_are_not_tested():
    import securetrack_cli as st
    from securetrack_cli.workflows.simulate import settings
    from securetrack_cli.workflows.stealth import plan_stealth

    sc = planar(spoof={"sensor": "gps", "kind": "bias", "bias": [1.0, 1.0]},
                detector=dict(CHI2, sensors=["camera"]), duration=2.0, runs=2)
    plan = plan_stealth(settings(sc), ["gps"], level=0.02)
    assert "does not test 'gps'" in plan.unbounded
    data = st.stealthy_reach(sc, policies=["gps"], level=0.02, cache=False)
    assert np.isinf(data.reach[0, :, -1]).all() and data.attrs["unbounded"]
    with pytest.raises(UserError, match="cusum"):
        plan_stealth(settings(planar(spoof=STEALTHY, detector=dict(CHI2, type="cusum"))),
                     ["gps"])
    with pytest.raises(UserError, match="attack_schedule"):
        plan_stealth(settings(planar(spoof=STEALTHY, detector=CHI2, attack_schedule=[
            {"from": 0.0, "alpha": 0.1}, {"from": 2.0, "alpha": 0.4}])), ["gps"])
    with pytest.raises(UserError, match="needs simulation.spoof"):
        plan_stealth(settings(planar()), ["gps"], level=0.02)
    from securetrack_cli.workflows.detect import check_detect

    with pytest.raises(UserError, match="stealthy"):
        check_detect(planar(spoof=STEALTHY, detector=CHI2))


def test_the_stealth_command_writes_shows_and_plots(capsys, isolated):
    """`stealth` writes /stealth with its frontier, `show --json` carries it, `plot` draws
    the frontier and the reach, and a bad level is one line, exit 2."""
    import json

    from clikit import GRID, assert_one_line_error, run, write

    cfg = write("c.yaml", "name: tiny\nwait: [0]\nalpha: [0.5]\n" + GRID + "simulation:\n"
                "  runs: 3\n  duration: 2.0\n"
                "  spoof: {sensor: gps, kind: stealthy, level: 0.05}\n"
                "  detector: {type: chi2, false_alarm: 0.01}\n")
    rc, out, err = run(capsys, "stealth", cfg, "--policy", "gps", "--policy", "camera",
                       "--frontier", "--reach-limit", "1", "-o", "st.h5", "-q", "--no-cache")
    assert rc == 0, err
    assert "steady reach" in out and "reach limit 1 m" in out
    rc, out, err = run(capsys, "show", "st.h5", "--json")
    doc = json.loads(out)["stealth"]
    assert set(doc["policies"]) == {"gps", "camera"} and doc["frontier"]["chosen"] is not None
    rc, out, err = run(capsys, "plot", "st.h5", "-o", "figs")
    assert rc == 0 and "stealth_frontier" in out and "stealth_reach" in out
    assert_one_line_error(*run(capsys, "stealth", cfg, "--level", "0.001", "-o", "x.h5"),
                          "--level")
