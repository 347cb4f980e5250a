"""``optimize --reach-limit``: against a plain loop over every policy weighed (P* and the
frontier's grid; for three sensors P* moved toward each sensor alone; each policy's reach
over all its runs), the chosen policy is the least-J one within the limit (ties: the
smaller reach), the least reach below every policy's, the jamming optimum above all; the
same for one job and two; its refusals are one line."""
from __future__ import annotations

import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.errors import UserError
from securetrack_cli.simulation.inputs import as_policy
from securetrack_cli.simulation.reach import largest_sum_of_norms, policy_reach
from securetrack_cli.workflows.stealth import frontier_grid

SPOOF = {"sensor": "gps", "kind": "stealthy", "level": 0.02}
CHI2 = {"type": "chi2", "false_alarm": 0.01}
#: The paper's physics, two slices, a short flight of few runs.
TINY = {"name": "reach-limit", "wait": [0], "alpha": [0.2, 0.5],
        "simulation": {"runs": 12, "duration": 2.0, "spoof": SPOOF, "detector": CHI2}}


def _plain(scenario, base, others):
    """Per slice k (D = 0): [(J, P, steady reach)] of P* and of ``others(P*)``, each reach
    over all the runs, by a plain loop."""
    from securetrack_cli.workflows.reach_limit import plan_reach_limit

    plan = plan_reach_limit(st.load_scenario(scenario), 1.0)
    sp = plan.stealth.simulation
    sim = sp.scenario.simulation
    out = {}
    for k, a in enumerate(base.alpha):
        mats = [np.asarray(base.policy[0, k])] + list(others(np.asarray(base.policy[0, k])))
        j = st.j_est_policies(np.stack(mats), alpha=a, wait=0, scenario=scenario)
        out[k] = [(float(jj), m, float(policy_reach(
            sp.inputs, sp.tracker, m, a, 0, sim.seed, sim.runs, plan.stealth.integrity,
            [sp.inputs.steps])[:, -1].mean())) for m, jj in zip(mats, j)]
    return out


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """Every policy weighed on TINY, by a plain loop, and the optimize result whose P* they
    start from."""
    cache = tmp_path_factory.mktemp("cache")
    base = st.run_optimize(TINY, cache=cache)
    grid = [as_policy(pq, 2) for pq in frontier_grid()]
    return base, _plain(TINY, base, lambda star: grid), cache


def _expected(rows, limit):
    within = [r for r in rows if r[2] <= limit * (1 + 1e-12)]
    if within:
        j = min(r[0] for r in within)
        return min((r for r in within if r[0] <= j * (1 + 1e-12)), key=lambda r: r[2])
    return min(rows, key=lambda r: (r[2], r[0]))


def _check(rl, rows, limit):
    for k, rr in rows.items():
        j, policy, reach = _expected(rr, limit)
        np.testing.assert_allclose(rl.policy[0, k], policy, atol=1e-12)
        assert rl.J[0, k] == pytest.approx(j, rel=1e-9)
        assert rl.reach[0, k] == pytest.approx(reach, rel=1e-9, abs=1e-300)
        assert rl.reach_star[0, k] == pytest.approx(rr[0][2], rel=1e-9, abs=1e-300)


@pytest.mark.parametrize("where", ["middle", "below all", "above all"])
def test_the_choice_is_the_plain_loops(plain, where):
    base, rows, cache = plain
    reaches = sorted(r[2] for rr in rows.values() for r in rr if r[2] > 0)
    limit = {"middle": float(np.median(reaches)), "below all": reaches[0] / 10,
             "above all": 10 * reaches[-1]}[where]
    rl = st.run_optimize(TINY, reach_limit=limit, cache=cache).reach_limited
    _check(rl, rows, limit)
    for k, rr in rows.items():
        if where == "above all":  # the jamming optimum, found first
            assert rl.J[0, k] == base.J_star[0, k] and rl.evaluated[0, k] == 1
        if where == "below all":  # the least reach, every policy's runs computed
            assert rl.reach[0, k] > limit and rl.evaluated[0, k] == len(rr)
    if where == "middle":
        assert np.any(rl.J > base.J_star) and np.all(rl.reach <= limit)


def test_one_job_or_two_the_same_numbers(plain):
    from securetrack_cli.workflows.reach_limit import plan_reach_limit, with_reach_limit

    base, rows, _ = plain
    plan = plan_reach_limit(st.load_scenario(TINY), float(np.median([r[2] for r in rows[0]])))
    one = with_reach_limit(base, plan).reach_limited
    two = with_reach_limit(base, plan, n_jobs=2).reach_limited
    for name in ("policy", "J", "reach", "reach_star", "evaluated"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))


@pytest.mark.parametrize("change, words", [
    ({"simulation": {"runs": 2}}, "needs simulation.spoof"),
    ({"simulation": {"runs": 2, "spoof": SPOOF, "detector": dict(CHI2, type="cusum")}},
     "cusum"),
    ({"simulation": {"runs": 2, "spoof": SPOOF, "detector": CHI2, "estimator": "ekf",
                     "plant": "nonlinear"}}, "linear"),
])
def test_what_the_reach_cannot_do_is_one_line(change, words):
    with pytest.raises(UserError) as exc:
        st.run_optimize({**TINY, **change}, reach_limit=1.0)
    assert words in str(exc.value) and "\n" not in str(exc.value)
    assert "reach_limit" in str(exc.value) or words != "needs simulation.spoof"


@pytest.mark.parametrize("limit", [0.0, -1.0, float("nan"), "far"])
def test_a_limit_that_is_no_distance_is_one_line(limit):
    with pytest.raises(UserError, match="reach_limit: must be a positive distance"):
        st.run_optimize(TINY, reach_limit=limit)


def test_the_direction_scan_is_the_plain_maximum():
    """max over unit w of sum_k sqrt(w' G_k w) against a dense scan of the half-circle."""
    rng = np.random.default_rng(3)
    f = rng.normal(size=(8, 5, 2, 3))
    grams = f @ np.swapaxes(f, 2, 3)
    th = np.linspace(0, np.pi, 20001)
    w = np.stack([np.cos(th), np.sin(th)], axis=1)
    plain = np.sqrt(np.einsum("krij,di,dj->krd", grams, w, w)).sum(0).max(axis=1)
    got = largest_sum_of_norms(grams)
    np.testing.assert_allclose(got, plain, rtol=1e-7)
    assert np.all(got >= plain * (1 - 1e-8))     # the ascent stops within 1e-9 of it


def test_the_optimize_command_writes_and_shows(capsys, isolated):
    """`optimize --reach-limit` writes /optimize/reach_limited, `show` prints it, `show
    --json` carries it (tests/test_every_scenario.py plots it); a limit without a spoof is
    one line."""
    import json

    from clikit import GRID, assert_one_line_error, run, write

    body = "wait: [0]\nalpha: [0.5]\n" + GRID + "simulation:\n  runs: 3\n  duration: 1.0\n"
    cfg = write("c.yaml", "name: tiny\n" + body + "  spoof: {sensor: gps, kind: stealthy, "
                "level: 0.05}\n  detector: {type: chi2, false_alarm: 0.01}\n")
    rc, out, err = run(capsys, "optimize", cfg, "--reach-limit", "1", "-o", "o.h5", "-q",
                       "--no-cache")
    assert rc == 0, err
    rc, out, err = run(capsys, "show", "o.h5")
    assert "reach limit 1 m" in out and "P* reach" in out
    rc, out, err = run(capsys, "show", "o.h5", "--json")
    doc = json.loads(out)["reach_limited"]
    assert doc["reach_limit"] == 1 and len(doc["policies"]) == 1
    bare = write("b.yaml", "name: bare\n" + body)
    assert_one_line_error(*run(capsys, "optimize", bare, "--reach-limit", "1", "-o", "x.h5"),
                          "--reach-limit needs simulation.spoof")


def test_three_sensors_weigh_p_star_moved_toward_each_sensor():
    """Three selectable sensors: the choice is the plain loop's over P* and (1 - t) P* +
    t 1 e_j' (t = 0.25, ..., 1, each sensor j); `stealth --policy P=[[...]]` takes their
    matrices (always-S1 as a matrix reaches what `gps` reaches)."""
    from pathlib import Path

    import yaml

    path = Path(__file__).resolve().parents[1] / "configs" / "three-sensors.yaml"
    three = yaml.safe_load(path.read_text(encoding="utf-8"))
    three.update(wait=[0], alpha=[0.0, 0.4])
    three["simulation"].update(runs=4, duration=1.0, spoof=SPOOF, detector=CHI2)
    base = st.run_optimize(three)
    corners = [np.outer(np.ones(3), np.eye(3)[j]) for j in range(3)]
    rows = _plain(three, base, lambda star: [(1 - t) * star + t * e for e in corners
                                            for t in (0.25, 0.5, 0.75, 1.0)])
    limit = float(np.median([r[2] for rr in rows.values() for r in rr]))
    rl = st.run_optimize(three, reach_limit=limit).reach_limited
    _check(rl, rows, limit)
    data = st.stealthy_reach(three, policies=["gps", "P=[[1,0,0],[1,0,0],[1,0,0]]"],
                             cache=False)
    assert data.reach_steady[0] > 0
    np.testing.assert_allclose(data.reach[1], data.reach[0], rtol=1e-12)
