"""The game against a strategic jammer (securetrack game): the Bernoulli jammer spends its
whole budget and the leader's value is optimize's J*(budget); the leader's value against
a brute-force min-max on a grid; dJ/dcorrelation against central differences and the
burst correlation on the edge its derivative points to; the Monte Carlo of the leader
policy against the best jammer below the bound; the command, its file and its refusals."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import securetrack_cli as st
from securetrack_cli.bound.gradient import gradient_jammer
from securetrack_cli.bound.solve import j_est_points
from securetrack_cli.model.chain import policy_matrix
from securetrack_cli.model.system import Attack, Sensor, System
from securetrack_cli.policy.game import BoundOracle, Family, best_response, solve_game

#: A scalar unstable plant x+ = 1.2 x + w: S1 jammed (loss), S2 secure and noisier.
SCALAR = {
    "name": "scalar-game",
    "plant": {"A": [[1.2]], "B": [[1.0]]},
    "sensors": [{"name": "s1", "measured": "all", "noise": 1.0, "jam": "loss"},
                {"name": "s2", "measured": ["x1"], "noise": 4.0}],
    "wait": [2],
    "alpha": [0.3],
    "attack": {"strategic": {"budget": [0.3, 0.6], "family": "bursty",
                             "correlation": [0.0, 0.8]}},
    "simulation": {"runs": 4, "duration": 2.0},
}
SYSTEM = System(np.array([[1.2]]), np.eye(1),
                (Sensor("s1", np.eye(1), np.eye(1), jam="loss"),
                 Sensor("s2", np.eye(1), 4.0 * np.eye(1))))


def _with(**strategic) -> dict:
    data = copy.deepcopy(SCALAR)
    data["attack"]["strategic"] = strategic
    return data


@pytest.fixture(scope="module")
def bursty_game():
    """The scalar scenario's game: bursty family, budgets 0.3 and 0.6 (a sweep), D = 2."""
    return st.run_game(SCALAR)


def _bursty(c: float) -> System:
    return System(SYSTEM.a, SYSTEM.w, SYSTEM.sensors, Attack("bursty", c))


def test_d_correlation_is_the_central_difference():
    """dJ/dc by the adjoint equals the central difference of J (two policies, two D)."""
    for (p, q), wait in (((0.3, 0.6), 1), ((0.8, 0.2), 2)):
        g = gradient_jammer(_bursty(0.4), policy_matrix(p, q), alpha=0.35, wait=wait)
        h = 1e-5
        js = [j_est_points(_bursty(0.4 + s * h), wait, 0.35, np.array([p]), np.array([q]),
                           1e-13)[0] for s in (1, -1)]
        assert g.dcorrelation == pytest.approx((js[0] - js[1]) / (2 * h), rel=1e-6)
        ja = [j_est_points(_bursty(0.4), wait, 0.35 + s * h, np.array([p]), np.array([q]),
                           1e-13)[0] for s in (1, -1)]
        assert g.dalpha == pytest.approx((ja[0] - ja[1]) / (2 * h), rel=1e-6)


def test_bernoulli_jammer_spends_its_budget_and_v_lead_is_optimizes_j_star():
    """J increases with alpha, so the best response is alpha = budget, and V_lead is
    optimize's J*(budget) (to its tolerance), a saddle point."""
    scenario = {"name": "paper-game", "wait": [0, 1], "alpha": [0.3],
                "attack": {"strategic": {"budget": 0.3}}}
    game = st.run_game(scenario)
    opt = st.run_optimize(scenario)
    assert not game.budget_sweep and game.V_lead.shape == (1, 2)
    np.testing.assert_allclose(game.alpha_best[0], 0.3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(game.V_lead[0], opt.J_star[:, 0], rtol=1e-7)
    assert np.all(game.saddle) and np.all(game.certified)
    assert np.all(game.derivative[0, :, 0] >= 0)     # dJ/dalpha: it would jam more
    # the paper's policy is the leader's here: the i.i.d. jammer is the strategic one
    np.testing.assert_allclose(game.J_iid_policy[0], game.V_lead[0], rtol=1e-7)


def test_v_lead_against_a_brute_force_min_max(bursty_game):
    """min over a fine (p, q) grid of the max over a fine (alpha, c) grid: V_lead is
    never above it (it minimises over the continuum) and within the grid's resolution."""
    step = 0.05
    v = np.arange(0.0, 1.0 + 1e-12, step)
    pp, qq = (x.ravel() for x in np.meshgrid(v, v, indexing="ij"))
    keep = pp + qq > 0
    pp, qq = pp[keep], qq[keep]
    b = 1   # budget 0.6
    budget = bursty_game.budget[b]
    for i, wait in enumerate(bursty_game.wait):
        worst = np.full(pp.size, -np.inf)
        for a in np.linspace(0.0, budget, 4):
            for c in (0.0, 0.4, 0.8):
                worst = np.maximum(worst, j_est_points(_bursty(c), int(wait), a, pp, qq))
        grid = float(worst.min())
        v_lead = float(bursty_game.V_lead[b, i])
        assert v_lead <= grid * (1 + 1e-9), (budget, wait)
        assert v_lead >= grid * (1 - 0.02), (budget, wait)   # the grid's resolution
    assert np.all(bursty_game.V_follow <= bursty_game.V_lead * (1 + 1e-9))   # weak duality


def test_best_response_certificate_and_the_correlation_edge(bursty_game):
    """At the best response the exact dJ/dc has the sign of the central difference, and
    the correlation sits on the edge its derivative points to."""
    low, high = bursty_game.correlation
    for b in range(len(bursty_game.budget)):
        for i, wait in enumerate(bursty_game.wait):
            p, q = bursty_game.policy[b, i]
            a, c = bursty_game.alpha_best[b, i], bursty_game.correlation_best[b, i]
            dc = bursty_game.derivative[b, i, 1]
            h = 1e-5
            cs = (min(c + h, 0.999), max(c - h, 0.0))
            js = [j_est_points(_bursty(x), int(wait), a, np.array([p]), np.array([q]),
                               1e-13)[0] for x in cs]
            central = (js[0] - js[1]) / (cs[0] - cs[1])
            assert np.sign(dc) == np.sign(central) or abs(dc) < 1e-8 * abs(js[0])
            assert bursty_game.certified[b, i]
            if dc > 1e-8:
                assert c == high
            elif dc < -1e-8:
                assert c == low


def test_a_price_per_jammed_step_keeps_the_jammer_home():
    """With a cost far above dJ/dalpha the payoff J - cost alpha falls in alpha: the best
    response is alpha = 0, certified by dU/dalpha <= 0 there."""
    oracle = BoundOracle(SYSTEM, 1, False, 1e-10, 100_000)
    fam = Family(0.6, cost=1e4)
    br = best_response(oracle, fam, np.array([0.3, 0.5]))
    assert br.s[0] == 0.0 and br.certified and br.derivative[0] < 0
    j0 = j_est_points(SYSTEM, 1, 0.0, np.array([0.3]), np.array([0.5]), 1e-10)[0]
    assert br.U == pytest.approx(j0, rel=1e-9)


class Separable:
    """A closed-form oracle: J = f(x) g(s), f = 1 + (p - 0.3)^2 + (q - 0.6)^2 (least 1 at
    (0.3, 0.6)), g = 5 - 4 (alpha - 0.25)^2 - 3 (c - 0.4)^2 (largest 5 at (0.25, 0.4)):
    a saddle point of value 5, the jammer's best response inside its box."""

    @staticmethod
    def _f(x):
        x = np.atleast_2d(x)
        return 1.0 + (x[:, 0] - 0.3) ** 2 + (x[:, 1] - 0.6) ** 2

    def j(self, x, s):
        return self._f(x) * (5 - 4 * (s[0] - 0.25) ** 2 - 3 * (s[1] - 0.4) ** 2)

    def grad(self, x, s):
        f = float(self._f(x)[0])
        return (float(self.j(x, s)[0]), -8 * (s[0] - 0.25) * f, -6 * (s[1] - 0.4) * f)

    def optimum(self, s, iid=False):
        c = 0.0 if iid else s[1]
        return np.array([0.3, 0.6]), float(self.j(np.array([0.3, 0.6]), np.array([s[0], c]))[0])


class Chase:
    """J = (p - alpha)^2 + 1: the jammer runs from the policy. Learned, the policy can do
    no better than p = budget / 2 (V_lead = 1 + budget^2 / 4); leading, the jammer is
    matched (V_follow = 1): no saddle point, the gap the price of being learned."""

    def j(self, x, s):
        return (np.atleast_2d(x)[:, 0] - s[0]) ** 2 + 1.0

    def grad(self, x, s):
        return float(self.j(x, s)[0]), -2.0 * (x[0] - s[0]), 0.0

    def optimum(self, s, iid=False):
        return np.array([s[0], 0.5]), 1.0


def test_an_interior_best_response_is_certified_and_the_saddle_value_is_exact():
    fam = Family(0.6, True, (0.0, 0.9))
    br = best_response(Separable(), fam, np.array([0.5, 0.5]))
    np.testing.assert_allclose(br.s, [0.25, 0.4], atol=1e-6)
    assert br.certified and np.all(br.curvature < 0) and np.all(np.abs(br.derivative) < 1e-5)
    r = solve_game(Separable(), fam)
    assert r.V_lead == pytest.approx(5.0, rel=1e-9) and r.V_follow == pytest.approx(5.0, rel=1e-9)
    assert r.saddle
    np.testing.assert_allclose(r.policy, [0.3, 0.6], atol=1e-4)


def test_without_a_saddle_point_the_gap_is_the_price_of_being_learned():
    r = solve_game(Chase(), Family(0.8))
    assert r.V_lead == pytest.approx(1.0 + 0.8 ** 2 / 4, rel=1e-6)
    assert r.V_follow == pytest.approx(1.0) and not r.saddle
    assert r.policy[0] == pytest.approx(0.4, abs=1e-4)
    assert r.response.s[0] in (0.0, 0.8) and r.response.certified


def test_solve_game_packs_and_unpacks():
    from securetrack_cli.policy.game import GameResult

    r = solve_game(Separable(), Family(0.4, True, (0.1, 0.5)))
    back = GameResult.unpack(r.pack())
    assert GameResult.valid(r.pack())
    for name in ("V_lead", "V_follow", "exchanges"):
        assert getattr(back, name) == getattr(r, name)
    np.testing.assert_array_equal(back.map_J, r.map_J)
    np.testing.assert_array_equal(back.response.s, r.response.s)


#: Two states (position, velocity), S1 reading the position (jammed), S2 both.
TWO = {
    "name": "two-game",
    "plant": {"A": [[1.0, 0.1], [0.0, 1.0]], "B": [[0.005], [0.1]], "states": ["p", "v"],
              "sample_time": 0.1},
    "sensors": [{"name": "a", "measured": ["p"], "noise": 1.0, "jam": "loss"},
                {"name": "b", "measured": ["p", "v"], "noise": [4.0, 1.0]}],
    "attack": {"strategic": {"budget": 0.3, "family": "bursty", "correlation": [0.0, 0.8]}},
    "simulation": {"reference": {"states": ["p", "v"]}, "runs": 40, "duration": 20.0,
                   "wait": 1},
}


def test_simulate_game_flies_the_leader_against_the_best_jammer(tmp_path):
    """simulate --policy game: the leader policy flown against the jammer's best response
    (the recorded attacker); steady mean tr(Pi_k) below the bound, as for every policy."""
    import yaml

    sim = st.run_simulation(TWO, policies=["game", "gps"], cache=tmp_path / "cache")
    game = st.run_game(dict(TWO, wait=[1]), cache=tmp_path / "cache")
    run = sim.policies["game"]
    assert (run.p, run.q) == tuple(game.policy[0, 0])
    assert sim.alpha == pytest.approx(float(game.alpha_best[0, 0]))
    assert run.J_bound == pytest.approx(float(game.V_lead[0, 0]), rel=1e-6)
    assert 0 < run.q < 1    # a policy that mixes its sensors: the Monte Carlo has spread
    steps = run.trace_cov.shape[1]
    per_run = run.trace_cov[:, steps - 2 * (steps // 4):].mean(axis=1)  # whole camera cycles
    mean, se = per_run.mean(), per_run.std(ddof=1) / np.sqrt(per_run.size)
    assert mean <= run.J_bound + 3 * se
    assert mean >= 0.95 * run.J_bound - 5 * se   # and not vacuous (measured: 0.994 J)
    cfg = st.load_scenario(yaml.safe_load(sim.info.config_yaml))
    assert cfg.attack.model == "bursty"
    assert cfg.attack.correlation == pytest.approx(float(game.correlation_best[0, 0]))


def test_simulate_game_refusals():
    """--policy game needs attack.strategic, and the jammer chooses alpha itself."""
    bare = copy.deepcopy(TWO)
    bare.pop("attack")
    with pytest.raises(st.UserError, match="--policy game: needs the strategic jammer of the "
                                           "scenario's attack.strategic"):
        st.run_simulation(bare, policies=["game"])
    with pytest.raises(st.UserError, match="--policy game: the jammer chooses its rate"):
        st.run_simulation(TWO, policies=["game"], alpha=0.3)
    sweep = st.run_sweep(dict(TWO, wait=[1], alpha=[0.3],
                              grid={"p": [0.0, 1.0], "q": [0.0, 1.0]}))
    with pytest.raises(st.UserError, match="--policy game: the jammer's best response replaces"):
        st.run_simulation(TWO, policies=["game", "optimal"], sweep=sweep)
    swept = copy.deepcopy(TWO)
    swept["attack"]["strategic"]["budget"] = [0.2, 0.4]
    with pytest.raises(st.UserError, match="budget is a sweep"):
        st.run_simulation(swept, policies=["game"])


def test_the_command_its_file_show_json_and_plot(tmp_path, capsys):
    from securetrack_cli import cli

    cfg = tmp_path / "s.yaml"
    data = _with(budget=0.4, family="bernoulli")
    data["wait"] = [1]
    cfg.write_text(json.dumps(data))
    out = tmp_path / "g.h5"
    assert cli.main(["game", str(cfg), "--budget", "0.2:0.4:0.2", "-o", str(out), "-q",
                     "--no-cache"]) == 0
    g = st.read_game(out)
    assert g.budget_sweep and list(g.budget) == [0.2, 0.4] and g.V_lead.shape == (2, 1)
    assert np.all(np.diff(g.V_lead[:, 0]) > 0)    # a larger budget hurts more
    capsys.readouterr()
    assert cli.main(["show", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["budget"] for r in doc["game"]["games"]] == [0.2, 0.4]
    assert doc["game"]["games"][0]["V_lead"] == pytest.approx(g.V_lead[0, 0])
    assert cli.main(["show", str(out)]) == 0
    assert "V_lead" in capsys.readouterr().out
    assert cli.main(["plot", str(out), "-o", str(tmp_path / "plots")]) == 0
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert names == ["game-budget.png", "game-map-D1-budget0.2.png", "game-map-D1-budget0.4.png"]


@pytest.mark.parametrize("args,fragment", [
    (["--budget", "1.5"], "--budget: must be in [0, 1], got 1.5"),
    (["--budget", "0.1:0.3"], "--budget: must be B or LOW:HIGH:STEP"),
    (["--budget", "x"], "--budget: must be B or LOW:HIGH:STEP (numbers)"),
])
def test_bad_budgets_are_one_line(tmp_path, capsys, args, fragment):
    from securetrack_cli import cli

    assert cli.main(["game", "-o", str(tmp_path / "g.h5"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1
    assert not (tmp_path / "g.h5").exists()


def test_what_the_game_refuses(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    with pytest.raises(st.UserError, match="a \\(p, q\\) policy of two selectable sensors"):
        st.run_game(root / "configs" / "three-sensors.yaml", budget=0.3)
    with pytest.raises(st.UserError, match="has no attack.strategic"):
        st.run_game(None)
    clear = copy.deepcopy(SCALAR)
    clear["sensors"][0]["jam"] = "none"
    with pytest.raises(st.UserError, match="no sensor of this scenario can be jammed"):
        st.run_game(clear)
