"""The adaptive policy (adaptive.py): estimator, policy table, probing, attacker schedule."""
from collections import deque

import numpy as np
from securetrack_cli.scenario.load import with_updates
import pytest
from scipy import stats

from securetrack_cli.policy import adaptive
from securetrack_cli.model import chain
from securetrack_cli.policy.adaptive import Prior, sample_adaptive_modes


def _uniforms(seed, runs, steps):
    rng = np.random.default_rng(seed)
    return rng.random((runs, steps)), rng.random((runs, steps))


# --------------------------------------------------------------------------- reproduction


@pytest.mark.parametrize("p,q,wait", [(0.3, 0.7, 0), (0.0, 1.0, 0), (1.0, 0.2, 2),
                                      (0.55, 0.15, 1), (1.0, 1.0, 3)])
def test_constant_table_reproduces_chain_sample_modes(p, q, wait):
    ua, us = _uniforms(1, 40, 400)
    attack = ua < 0.35
    expect = chain.sample_modes(p, q, wait, attack, us)
    table = np.array([0.0, 0.5, 1.0])
    modes, alpha_hat, policy = sample_adaptive_modes(
        attack, us, wait, table, np.full(3, p), np.full(3, q), probe=0.0, prior=Prior(0.2))
    assert modes.dtype == expect.dtype
    np.testing.assert_array_equal(modes, expect)
    np.testing.assert_array_equal(policy[..., 0], p)
    np.testing.assert_array_equal(policy[..., 1], q)


def test_scheduled_modes_with_a_constant_policy_are_chain_sample_modes():
    ua, us = _uniforms(8, 20, 300)
    attack = ua < 0.5
    for p, q, wait in ((0.3, 0.7, 0), (1.0, 0.1, 2)):
        np.testing.assert_array_equal(
            adaptive.sample_scheduled_modes(attack, us, wait, np.full(300, p), np.full(300, q)),
            chain.sample_modes(p, q, wait, attack, us))
    # a policy switch at k = 150: the first half is chain(0, 1), paths differ after
    p = np.where(np.arange(300) < 150, 0.0, 1.0)
    modes = adaptive.sample_scheduled_modes(attack, us, 0, p, 1.0 - p)
    np.testing.assert_array_equal(modes[:, :151], chain.sample_modes(0.0, 1.0, 0, attack, us)[:, :151])
    assert np.all(modes[:, 152:] == 3)


def test_constant_table_that_meets_the_probe_floor_is_unchanged_by_it():
    ua, us = _uniforms(2, 30, 300)
    attack = ua < 0.6
    expect = chain.sample_modes(0.3, 0.7, 1, attack, us)
    modes, _, _ = sample_adaptive_modes(attack, us, 1, np.array([0.0, 1.0]), np.full(2, 0.3),
                                        np.full(2, 0.7), probe=0.05, prior=Prior(0.5))
    np.testing.assert_array_equal(modes, expect)


# --------------------------------------------------------------------------- plain reference


def _reference(attack, switch, wait, ta, tp, tq, window, probe, prior):
    """One run at a time, one step at a time, with a deque as the window (virtual entries
    first) and scalar formulas: an independent implementation of the module docstring."""
    runs, steps = attack.shape
    m = wait + 3
    modes = np.zeros((runs, steps), int)
    ahat = np.zeros((runs, steps))
    pol = np.zeros((runs, steps, 2))
    for i in range(runs):
        win = deque([prior.alpha] * prior.count, maxlen=window)
        r = 1 + int(attack[i, 0])
        p = q = None
        for k in range(steps):
            if k > 0:
                if r <= 2:
                    r = 3 if switch[i, k] < p else 1 + int(attack[i, k])
                elif r == m:
                    r = 1 + int(attack[i, k]) if switch[i, k] < q else 3
                else:
                    r += 1
            modes[i, k] = r
            if r <= 2:
                win.append(1.0 if r == 2 else 0.0)
            a = sum(win) / len(win) if win else prior.alpha
            ahat[i, k] = a
            p = float(np.interp(a, ta, tp))
            q = float(np.interp(a, ta, tq))
            if probe > 0 and q / (q + (wait + 1) * p) < probe:
                q = min(1.0, probe * (wait + 1) * p / (1 - probe))
                if q / (q + (wait + 1) * p) < probe - 1e-12:
                    p = q * (1 - probe) / (probe * (wait + 1))
            pol[i, k] = p, q
    return modes, ahat, pol


@pytest.mark.parametrize("wait,window,probe,prior", [(0, 20, 0.05, Prior(0.6, 10)),
                                                      (2, 7, 0.3, Prior(0.1, 7)),
                                                      (1, 30, 0.0, Prior(0.4, 0))])
def test_matches_a_plain_per_run_reference(wait, window, probe, prior):
    ua, us = _uniforms(3 + wait, 12, 500)
    alpha_true = adaptive.alpha_schedule([(0.0, 0.05), (15.0, 0.9), (35.0, 0.3)], 500, 0.1)
    attack = adaptive.attacks(ua, alpha_true)
    ta = np.array([0.0, 0.3, 0.4, 0.45, 1.0])
    tp = np.array([0.0, 0.0, 0.5, 1.0, 1.0])
    tq = np.array([1.0, 1.0, 1.0, 0.0, 0.0])
    got = sample_adaptive_modes(attack, us, wait, ta, tp, tq, window, probe, prior)
    ref = _reference(attack, us, wait, ta, tp, tq, window, probe, prior)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[2], ref[2], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- the estimator


def test_estimator_is_binomial_on_a_constant_alpha_gps_only():
    """All-GPS table: every step is an attempt; once the window is full alpha_hat * window
    is Binomial(window, alpha) at any fixed step (chi-square on counts, mean, variance)."""
    window, alpha, runs = 50, 0.3, 4000
    ua, us = _uniforms(4, runs, 120)
    _, ahat, _ = sample_adaptive_modes(ua < alpha, us, 0, np.array([0.0, 1.0]), np.zeros(2),
                                       np.ones(2), window, 0.05, Prior(0.9, 10))
    for k in (window - 1, 119):
        counts = np.rint(ahat[:, k] * window).astype(int)
        np.testing.assert_allclose(counts, ahat[:, k] * window, atol=1e-9)
        mean_se = np.sqrt(window * alpha * (1 - alpha) / runs)
        assert abs(counts.mean() - window * alpha) < 4 * mean_se
        var = window * alpha * (1 - alpha)
        # s.e. of a sample variance ~ var * sqrt(2 / runs) (close to normal here)
        assert abs(counts.var(ddof=1) - var) < 4 * var * np.sqrt(2.0 / runs) * 1.2
        mid = np.arange(8, 23)  # bins 0..7, 8, ..., 22, 23..50 (all expected >= 5)
        obs = np.array([np.sum(counts <= 7)] + [np.sum(counts == c) for c in mid]
                       + [np.sum(counts >= 23)])
        pmf = stats.binom(window, alpha)
        exp = np.array([pmf.cdf(7)] + [pmf.pmf(c) for c in mid] + [pmf.sf(22)]) * runs
        assert exp.min() >= 5
        assert stats.chisquare(obs, exp).pvalue > 1e-3


def test_estimator_is_binomial_after_the_nth_attempt_under_an_adaptive_policy():
    """With a mixed adaptive policy the attempts come at random times that depend on past
    jams; the estimate right after each run's 2 * window-th attempt is still
    Binomial(window, alpha) / window (each attempt's jam is independent of the decision)."""
    window, alpha, runs, steps = 25, 0.45, 3000, 400
    ua, us = _uniforms(5, runs, steps)
    ta = np.array([0.0, 0.4, 0.5, 1.0])
    modes, ahat, _ = sample_adaptive_modes(ua < alpha, us, 1, ta, np.array([0.0, 0.2, 0.9, 1.0]),
                                           np.array([1.0, 0.8, 0.1, 0.0]), window, 0.2,
                                           Prior(0.1, 25))
    tried = np.cumsum(modes <= 2, axis=1)
    ok = tried[:, -1] >= 2 * window
    assert ok.mean() > 0.99
    k = np.argmax(tried >= 2 * window, axis=1)[ok]
    counts = np.rint(ahat[ok, k] * window).astype(int)
    n = counts.size
    assert abs(counts.mean() - window * alpha) < 4 * np.sqrt(window * alpha * (1 - alpha) / n)
    pmf = stats.binom(window, alpha)
    lo, hi = 6, 16
    obs = np.array([np.sum(counts <= lo)] + [np.sum(counts == c) for c in range(lo + 1, hi)]
                   + [np.sum(counts >= hi)])
    exp = np.array([pmf.cdf(lo)] + [pmf.pmf(c) for c in range(lo + 1, hi)]
                   + [pmf.sf(hi - 1)]) * n
    assert exp.min() >= 5
    assert stats.chisquare(obs, exp).pvalue > 1e-3


def test_prior_fills_the_window_and_leaves_it():
    """No attempts jammed: alpha_hat = a0 * virtual / (real + virtual) with the virtual
    attempts pushed out once real + virtual exceeds the window."""
    window, n0, a0 = 10, 4, 0.5
    attack = np.zeros((1, 20), bool)
    _, ahat, _ = sample_adaptive_modes(attack, np.ones((1, 20)), 0, np.array([0.0, 1.0]),
                                       np.zeros(2), np.ones(2), window, 0.0, Prior(a0, n0))
    expect = []
    for real in range(1, 21):
        virtual = max(0, n0 - max(0, n0 + real - window))
        expect.append(a0 * virtual / (min(real, window) + virtual))
    np.testing.assert_allclose(ahat[0], expect)
    # by hand: 9 real (clear) + 1 virtual (0.5) -> 0.05; the 10th real pushes it out
    assert ahat[0, 8] == pytest.approx(0.05) and ahat[0, 9] == 0.0
    assert ahat[0, 0] == pytest.approx(2.0 / 5.0)  # (4 x 0.5 + 0) / 5


# --------------------------------------------------------------------------- policy switch


def test_policy_switch_follows_a_synthetic_jump():
    """No attacks for 300 steps, then every GPS attempt is jammed. On the all-GPS policy the
    estimate climbs by exactly 1/window per step, the policy starts leaving the GPS at the
    first estimate above the table's 0.4, and on the camera the GPS is still tried a
    fraction `probe` of the steps."""
    runs, steps, window, probe = 200, 3000, 50, 0.05
    attack = np.zeros((runs, steps), bool)
    attack[:, 300:] = True
    _, us = _uniforms(6, runs, steps)
    ta = np.array([0.0, 0.4, 0.45, 1.0])
    modes, ahat, pol = sample_adaptive_modes(attack, us, 0, ta, np.array([0.0, 0.0, 1.0, 1.0]),
                                             np.array([1.0, 1.0, 0.0, 0.0]), window, probe,
                                             Prior(0.1, 10))
    assert np.all(modes[:, :300] == 1)
    np.testing.assert_allclose(ahat[:, 299], 0.0)
    j = np.arange(21)
    np.testing.assert_allclose(ahat[:, 300:321], np.broadcast_to((j + 1) / window, (runs, 21)))
    assert np.all(pol[:, :320, 0] == 0.0) and np.all(pol[:, :320, 1] == 1.0)
    assert np.all(pol[:, 320, 0] > 0)                # the first estimate above 0.4 (21/50)
    assert np.all(modes[:, :321] <= 2)               # nothing left the GPS before
    assert np.all(ahat[:, -1] == 1.0)
    np.testing.assert_allclose(pol[:, -1], np.broadcast_to([1.0, probe / (1 - probe)], (runs, 2)))
    late = modes[:, 1500:]
    share = np.mean(late <= 2)  # 300 000 correlated steps; a wrong floor would be far off
    assert abs(share - probe) < 0.005


# --------------------------------------------------------------------------- attacker and CRN


def test_alpha_schedule_and_time_average():
    a = adaptive.alpha_schedule([(0.0, 0.1), (60.0, 0.85)], 1200, 0.1)
    assert a.shape == (1200,)
    assert np.all(a[:600] == 0.1) and np.all(a[600:] == 0.85)
    assert adaptive.time_average([(0.0, 0.1), (60.0, 0.85)], 120.0) == pytest.approx(0.475)
    assert adaptive.time_average([(0.0, 0.2), (30.0, 1.0), (200.0, 0.0)], 60.0) == pytest.approx(0.6)
    for bad in ([], [(1.0, 0.1)], [(0.0, 0.1), (0.0, 0.2)], [(0.0, 1.5)]):
        with pytest.raises(ValueError):
            adaptive.alpha_schedule(bad, 10, 0.1)


def test_common_random_numbers_same_attacks_for_every_policy():
    """The attacks come from the attack uniforms and the schedule only; a GPS step is state
    2 exactly when it is attacked, under the fixed and the adaptive policies alike."""
    ua, us = _uniforms(7, 50, 600)
    alpha_true = adaptive.alpha_schedule([(0.0, 0.1), (30.0, 0.85)], 600, 0.1)
    attack = adaptive.attacks(ua, alpha_true)
    np.testing.assert_array_equal(attack, adaptive.attacks(ua.copy(), alpha_true))
    assert abs(attack[:, :300].mean() - 0.1) < 0.02 and abs(attack[:, 300:].mean() - 0.85) < 0.02
    ta = np.array([0.0, 0.4, 0.45, 1.0])
    paths = [chain.sample_modes(0.0, 1.0, 0, attack, us), chain.sample_modes(1.0, 0.0, 0, attack, us),
             sample_adaptive_modes(attack, us, 0, ta, np.array([0.0, 0.0, 1.0, 1.0]),
                                   np.array([1.0, 1.0, 0.0, 0.0]), prior=Prior(0.475))[0]]
    for modes in paths:
        gps = modes <= 2
        np.testing.assert_array_equal(modes[gps] == 2, attack[gps])


def test_probe_floor():
    p = np.array([1.0, 1.0, 0.5, 0.0, 0.2, 1.0])
    q = np.array([0.0, 0.5, 0.01, 0.0, 0.9, 0.0])
    for wait, probe in ((0, 0.05), (3, 0.3), (10, 0.5)):
        pn, qn = adaptive.probe_floor(p, q, wait, probe)
        with np.errstate(invalid="ignore"):
            before = q / (q + (wait + 1) * p)
            share = qn / (qn + (wait + 1) * pn)
        ok = before >= probe
        np.testing.assert_array_equal(pn[ok], p[ok])
        np.testing.assert_array_equal(qn[ok], q[ok])
        changed = ~ok & np.isfinite(before)
        np.testing.assert_allclose(share[changed], probe, rtol=1e-12)  # no more than needed
        assert np.all((pn >= 0) & (pn <= 1) & (qn >= 0) & (qn <= 1))
    with pytest.raises(ValueError):
        adaptive.probe_floor(p, q, 0, 1.0)


# --------------------------------------------------------------------------- file and figures


def test_defence_datasets_round_trip(tmp_path):
    from securetrack_cli.data.provenance import result_info
    from securetrack_cli.data.simulate import Adaptation, PolicyRun, SimulateData
    from securetrack_cli.scenario.load import default_scenario
    from securetrack_cli.store.files import read_simulate, save

    runs, steps = 3, 5
    rng = np.random.default_rng(0)
    pol = dict(p=np.nan, q=np.nan, J_bound=np.nan, position=rng.random((runs, steps + 1, 3)),
               error=rng.random((runs, steps + 1)), trace_cov=rng.random((runs, steps + 1)),
               sensor=np.ones((runs, steps), np.int8), attack=np.zeros((runs, steps), bool),
               cost=rng.random(runs))
    path = tmp_path / "s.h5"
    ah, pp = rng.random((runs, steps)), rng.random((runs, steps, 2))
    at = np.array([0.1, 0.1, 0.85, 0.85, 0.85])
    policies = {"adaptive": PolicyRun(**pol, adaptive=Adaptation(ah, pp)),
                "gps": PolicyRun(**dict(pol, p=0.0, q=1.0, J_bound=1.0))}
    save(SimulateData(info=result_info(default_scenario(), "simulate"), alpha=0.475, wait=0,
                      runs=runs, steps=steps, seed=1, plant="linear", sample_time=0.1,
                      time=np.arange(steps + 1) * 0.1, reference=np.zeros((steps + 1, 3)),
                      policies=policies, alpha_true=at), path)
    d = read_simulate(path)
    np.testing.assert_array_equal(d.alpha_true, at)
    assert [k for k, run in d.policies.items() if run.adaptive is not None] == ["adaptive"]
    np.testing.assert_array_equal(d.policies["adaptive"].adaptive.policy, pp)
    assert set(d.policies) == {"adaptive", "gps"} and d.policies["gps"].adaptive is None


def test_adaptive_figures_draw_the_estimate_and_policy():
    from securetrack_cli.plots.simulate import defence_figures

    from securetrack_cli.data.simulate import Adaptation, PolicyRun, SimulateData

    rng = np.random.default_rng(1)
    ah = rng.random((20, 30))
    pol = rng.random((20, 30, 2))
    run = PolicyRun(np.nan, np.nan, np.nan, *(np.zeros(1),) * 6, adaptive=Adaptation(ah, pol))
    data = SimulateData(None, 0.3, 0, 20, 30, 0, "linear", 0.1, np.arange(31) * 0.1,
                        np.zeros((31, 3)), {"adaptive": run}, alpha_true=np.full(30, 0.3))
    figs = defence_figures(data)
    assert set(figs) == {"adaptive-alpha-hat", "adaptive-policy"}
    lines = {ln.get_label(): ln for ln in figs["adaptive-alpha-hat"].axes[0].get_lines()}
    np.testing.assert_allclose(lines["α̂ (mean)"].get_ydata(), ah.mean(axis=0))
    np.testing.assert_array_equal(lines["true α"].get_ydata(), 0.3)
    lines = {ln.get_gid(): ln for ln in figs["adaptive-policy"].axes[0].get_lines()}
    np.testing.assert_allclose(lines["q"].get_ydata(), pol[..., 1].mean(axis=0))
    np.testing.assert_allclose(lines["p"].get_ydata(), pol[..., 0].mean(axis=0))


# --------------------------------------------------------------------------- config keys

_BASE = "name: t\nsimulation:\n  duration: 120.0\n"


def test_defence_config_keys_parse_and_round_trip():
    from securetrack_cli.scenario.load import default_scenario, loads_config

    s = loads_config(_BASE + "  attack_schedule: [{from: 0, alpha: 0.1}, {from: 60, alpha: 0.85}]\n"
                     "  adaptive: {window: 30, probe: 0.1}\n  robust: [0.1, 0.85]\n")
    sc = s.simulation
    assert sc.attack_schedule == ((0.0, 0.1), (60.0, 0.85))
    assert (sc.adaptive_window, sc.adaptive_probe, sc.robust) == (30, 0.1, (0.1, 0.85))
    assert with_updates(s) == s
    # a config without the keys keeps its resolved form (and so its hash)
    assert "attack_schedule" not in default_scenario().to_dict()["simulation"]
    d = loads_config(_BASE + "  adaptive: {probe: 0.2}\n").simulation
    assert (d.adaptive_window, d.adaptive_probe) == (50, 0.2)


@pytest.mark.parametrize("text,where", [
    ("  attack_schedule: []\n", "simulation.attack_schedule:"),
    ("  attack_schedule: [{from: 1.0, alpha: 0.1}]\n", "simulation.attack_schedule[0].from:"),
    ("  attack_schedule: [{from: 0, alpha: 1.5}]\n", "simulation.attack_schedule[0].alpha:"),
    ("  attack_schedule: [{from: 0, alpha: 0.1}, {from: 0, alpha: 0.2}]\n",
     "simulation.attack_schedule[1].from:"),
    ("  attack_schedule: [{from: 0, alpha: 0.1}, {from: 130, alpha: 0.2}]\n",
     "simulation.attack_schedule[1].from:"),
    ("  attack_schedule: [{from: 0}]\n", "simulation.attack_schedule[0]: missing"),
    ("  attack_schedule: [{from: 0, alpa: 0.1}]\n", "did you mean 'alpha'"),
    ("  adaptive: {window: 0}\n", "simulation.adaptive.window:"),
    ("  adaptive: {window: 2.5}\n", "simulation.adaptive.window:"),
    ("  adaptive: {probe: 1.0}\n", "simulation.adaptive.probe:"),
    ("  adaptive: {probe: -0.1}\n", "simulation.adaptive.probe:"),
    ("  robust: [0.5, 0.2]\n", "simulation.robust:"),
    ("  robust: [0.5]\n", "simulation.robust:"),
    ("  robust: [0.1, yes]\n", "simulation.robust[1]:"),
])
def test_defence_config_errors_name_the_key(text, where):
    from securetrack_cli.scenario.load import loads_config
    from securetrack_cli.errors import UserError

    with pytest.raises(UserError) as exc:
        loads_config(_BASE + text, "c.yaml")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("c.yaml: ") and where in msg


# --------------------------------------------------------------------------- closed loop hook


def test_run_policies_flies_the_adaptive_sampler_on_the_common_draws():
    """Through simulate.run_policies: the adaptive policy's mode path is the one
    sample_adaptive_modes gives on the run's own draws, its attacks are the fixed policies'
    attacks, and tr(Pi_k) equals the covariance recursion on that path; a constant table
    (probe 0) gives exactly the fixed policy's results."""
    from securetrack_cli.simulation import montecarlo as simulate
    from securetrack_cli.simulation.inputs import SimulationInputs, draw_runs
    from securetrack_cli.simulation.plain import kalman_covariances
    from securetrack_cli.scenario.load import loads_config

    s = loads_config("name: t\nsimulation: {duration: 6.0}\n")
    inputs = SimulationInputs.from_scenario(s)
    steps = inputs.steps
    at = adaptive.alpha_schedule([(0.0, 0.1), (3.0, 0.9)], steps, inputs.sample_time)
    ta = np.array([0.0, 0.4, 0.45, 1.0])
    ad = adaptive.AdaptivePolicy(ta, np.array([0.0, 0.0, 1.0, 1.0]), np.array([1.0, 1.0, 0.0, 0.0]),
                                 window=5, probe=0.05, prior=Prior(0.5, 5))
    const = adaptive.AdaptivePolicy(ta, np.full(4, 0.3), np.full(4, 0.6), probe=0.0)
    res = simulate.run_policies(inputs, {"gps": (0.0, 1.0), "adaptive": ad, "const": const,
                                         "p=0.3,q=0.6": (0.3, 0.6)},
                                0.5, 0, 6, 11, alpha_true=at, chunk_runs=4)
    draws = draw_runs(11, 6, range(6), 12, 12, steps)
    attack = adaptive.attacks(draws.u_attack, at)
    modes, ahat, pol = adaptive.sample_adaptive_modes(attack, draws.u_switch, 0, ta, ad.table_p,
                                                      ad.table_q, 5, 0.05, Prior(0.5, 5))
    r = res.policies["adaptive"]
    np.testing.assert_array_equal(r.sensor, modes)
    np.testing.assert_array_equal(r.adaptive.alpha_hat, ahat)
    np.testing.assert_array_equal(r.adaptive.policy, pol)
    for name in ("gps", "adaptive", "const"):
        np.testing.assert_array_equal(res.policies[name].attack, attack)
    _, _, c, v_gps, v_camera = inputs.system.paper_matrices()
    np.testing.assert_allclose(r.trace_cov, kalman_covariances(
        inputs.A, inputs.W, c, v_gps, v_camera, inputs.X0, modes, 0),
        rtol=1e-12)
    for key in ("sensor", "trace_cov", "position", "cost"):
        np.testing.assert_array_equal(getattr(res.policies["const"], key),
                                      getattr(res.policies["p=0.3,q=0.6"], key))
    assert np.isnan(r.p) and np.isnan(res.policies["gps"].J_bound)  # alpha varies: no bound
    np.testing.assert_array_equal(res.alpha_true, at)


# --------------------------------------------------------------------------- CLI

_CLI_CFG = """\
name: switching
wait: [0]
alpha: [0.0, 0.25, 0.5, 0.75, 1.0]
grid:
  p: {start: 0.0, stop: 1.0, step: 0.25}
  q: {start: 0.0, stop: 1.0, step: 0.25}
simulation:
  duration: 8.0
  runs: 4
  attack_schedule: [{from: 0, alpha: 0.1}, {from: 4.0, alpha: 0.9}]
  adaptive: {window: 10, probe: 0.1}
"""


def test_cli_simulate_adaptive_under_a_schedule(tmp_path, capsys):
    import h5py

    from clikit import run, write

    cfg = write(tmp_path / "s.yaml", _CLI_CFG)
    out = tmp_path / "sim.h5"
    rc, so, se = run(capsys, "simulate", cfg, "--wait", "0", "--policy", "gps", "--policy",
                     "adaptive", "--cache-dir", tmp_path / "cache", "-o", out, "-q", "-j", "1")
    assert rc == 0, se
    assert "design alpha" in so and "per schedule segment" in so
    at = adaptive.alpha_schedule([(0.0, 0.1), (4.0, 0.9)], 80, 0.1)
    with h5py.File(out, "r") as f:
        g = f["simulate"]
        assert g.attrs["alpha"] == pytest.approx(0.5)       # the schedule's time average
        np.testing.assert_array_equal(g["alpha_true"][()], at)
        assert g["adaptive/alpha_hat"].shape == (4, 80)
        assert g["adaptive/policy"].shape == (4, 80, 2)
        np.testing.assert_array_equal(g["adaptive/attack"][()], g["gps/attack"][()])
        sensor, ah = g["adaptive/sensor"][()], g["adaptive/alpha_hat"][()]
        pol = g["adaptive/policy"][()]
    # the estimator's prior (min(10, window) = 10 virtual attempts at the design alpha 0.5
    # fill the window of 10; the first real attempt pushes one out) and the GPS share floor
    assert ah[0, 0] == pytest.approx((9 * 0.5 + (sensor[0, 0] == 2)) / 10)
    share = pol[..., 1] / (pol[..., 1] + pol[..., 0])
    assert np.all(share >= 0.1 - 1e-12)
    rc, so, se = run(capsys, "show", out, "--check")
    assert rc == 0, se
    assert "attacker   alpha 0.1 from step 0, 0.9 from step 40" in so
    assert "adaptive: alpha_hat mean" in so
    rc, so, se = run(capsys, "plot", out, "-o", tmp_path / "plots")
    assert rc == 0, se
    assert (tmp_path / "plots" / "adaptive-alpha-hat.png").exists()
    assert (tmp_path / "plots" / "adaptive-policy.png").exists()


@pytest.mark.parametrize("args,msg", [
    (["--policy", "robust"], "--policy robust: needs an interval"),
    (["--policy", "robust", "--robust", "0.9:0.1"], "--robust: need 0 <= LOW <= HIGH <= 1, got string '0.9:0.1'"),
    (["--policy", "robust", "--robust", "0.1-0.9"], "expected LOW:HIGH"),
])
def test_cli_simulate_defence_errors(tmp_path, capsys, args, msg):
    from clikit import run, write

    cfg = write(tmp_path / "s.yaml", _CLI_CFG)
    rc, so, se = run(capsys, "simulate", cfg, "--wait", "0", *args, "-o", tmp_path / "x.h5", "-q")
    assert rc == 2 and msg in se and len(se.strip().splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()


def test_segment_means_average_each_schedule_segment_after_the_settle_time():
    from securetrack_cli.workflows.defences import segment_means

    time = np.arange(1201) * 0.1
    tr = np.where(time < 60.0, 1.0, 2.0)[None, :] * np.array([[1.0], [3.0]])
    tr[:, time < 10.0] = 100.0            # start-up transient, excluded
    tr[:, (time >= 60.0) & (time < 70.0)] = 50.0   # switching transient, excluded
    segs = segment_means(time, tr, [(0.0, 0.1), (60.0, 0.85)])
    assert [(a, b, c) for a, b, c, _ in segs] == [(0.0, 60.0, 0.1), (60.0, 120.0, 0.85)]
    assert segs[0][3] == pytest.approx(2.0) and segs[1][3] == pytest.approx(4.0)
