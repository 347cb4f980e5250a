"""Integrity attacks (simulation.spoof, simulation.detector): the keys, the detectors'
calibration, superposition, flip, ramp scaling, reject and the exact detect figures, each
against an independent computation."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy import stats

from securetrack_cli.errors import UserError
from securetrack_cli.scenario.load import default_scenario, parse_config
from securetrack_cli.simulation import detection
from securetrack_cli.simulation.inputs import SensorLayout, SimulationInputs, draw_runs
from securetrack_cli.simulation.montecarlo import simulate_batch
from securetrack_cli.simulation.spoof import Detector, Integrity, Spoof
from securetrack_cli.simulation.tracker import Tracker
from securetrack_cli.simulation.spoof import Integrity

#: A planar double integrator with a GPS (jammed, lost) and a camera reading x, y.
PLANAR = {
    "name": "planar",
    "plant": {"time": "continuous", "sample_time": 0.1, "states": ["x", "y", "vx", "vy"],
              "A": [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]],
              "B": [[0, 0], [0, 0], [1, 0], [0, 1]]},
    "sensors": [{"name": "gps", "measured": ["x", "y"], "noise": 1.0, "jam": "loss"},
                {"name": "camera", "measured": ["x", "y"], "noise": 4.0}],
    "noise": {"process": [1e-4, 1e-4, 1e-2, 1e-2], "initial": 1.0},
    "wait": [0], "alpha": [0.2],
    "simulation": {"reference": {"states": ["x", "y"], "center": [0.0, 0.0], "radius": 5.0,
                                 "period": 20.0},
                   "duration": 6.0, "runs": 40, "alpha": 0.0},
}


def planar(**sim):
    data = copy.deepcopy(PLANAR)
    data["simulation"].update(sim)
    return parse_config(data)


def _setup(scenario, runs, seed=3, wait=0):
    inputs = SimulationInputs.from_scenario(scenario)
    layout = SensorLayout.build(inputs.system, wait)
    draws = draw_runs(seed, runs, range(runs), inputs.A.shape[0], layout.b_max, inputs.steps)
    return inputs, Tracker.build(inputs), layout, draws


GPS_ONLY = (0.0, 1.0)


# --------------------------------------------------------------------------- keys

@pytest.mark.parametrize("sim, words", [
    ({"spoof": {"sensor": "lidar", "kind": "bias", "bias": [1.0]}}, "unknown sensor 'lidar'"),
    ({"spoof": {"sensor": "gps", "kind": "bias"}}, "needs 'bias'"),
    ({"spoof": {"sensor": "gps", "kind": "ramp"}}, "needs 'rate'"),
    ({"spoof": {"sensor": "gps", "kind": "replay", "start": 2.0}}, "needs 'replay_from'"),
    ({"spoof": {"sensor": "gps", "kind": "ramp", "states": ["vx"], "rate": [1.0]}},
     "not measured by 'gps'"),
    ({"spoof": {"sensor": "gps", "kind": "bias", "states": ["x"], "bias": [1.0, 2.0]}},
     "list of 1 numbers"),
    ({"spoof": {"sensor": "gps", "kind": "replay", "start": 2.0, "replay_from": 3.0}},
     "must be before start"),
    ({"spoof": {"sensor": "gps", "kind": "bias", "bias": [1, 1], "start": 9.0}},
     "not before the end"),
    ({"detector": {"type": "chi2", "false_alarm": 1.5}}, "must be in (0, 1)"),
    ({"detector": {"type": "chi2", "on_alarm": "switch"}}, "every one"),
    ({"detector": {"type": "none", "on_alarm": "reject"}}, "type none raises none"),
    ({"detector": {"type": "chi3"}}, "did you mean 'chi2'"),
])
def test_bad_keys_are_one_line_errors(sim, words):
    with pytest.raises(UserError) as exc:
        planar(**sim)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_keys_enter_the_config_not_the_physics():
    plain = planar()
    spoofed = planar(spoof={"sensor": "gps", "kind": "ramp", "states": ["x"], "start": 2.0,
                            "rate": [0.5]},
                     detector={"type": "chi2", "sensors": ["gps"], "on_alarm": "switch"})
    assert spoofed.physics_sha256() == plain.physics_sha256()
    assert spoofed.config_sha256() != plain.config_sha256()
    assert "spoof" not in plain.to_dict()["simulation"]
    again = parse_config(spoofed.to_dict())
    assert again.simulation == spoofed.simulation
    default = default_scenario()
    assert "detector" not in default.to_dict()["simulation"]


# --------------------------------------------------------------------------- clean runs

def test_the_integrity_loop_without_spoof_equals_the_kernel():
    """The numpy loop itself (no spoof, a chi2 detector that only watches) against the
    compiled kernel on the same mode paths."""
    from securetrack_cli.simulation.flight import fly

    sc = planar()
    inputs, tracker, layout, draws = _setup(sc, 30)
    ref = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout)
    modes = ref["sensor"].astype(np.int64)
    got = fly(inputs, tracker, modes, ref["attack"], draws, layout,
                             Integrity(None, Detector("chi2", (0,))), "linear")
    for key in ("position", "error", "trace_cov", "cost"):
        np.testing.assert_allclose(got[key], ref[key], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got["sensor"], ref["sensor"])


@pytest.mark.parametrize("on_alarm", ["none", "switch"])
def test_a_run_no_reaction_touched_is_the_jammers_run_bit_for_bit(on_alarm):
    """No spoof: with on_alarm none every run, with switch every run without an alarm,
    equals the run without a detector exactly; a switched run differs."""
    sc = planar()
    inputs, tracker, layout, draws = _setup(sc, 40)
    ref = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout)
    det = Detector("chi2", (0,), level=0.002, on_alarm=on_alarm, hold=10, switch_to=1)
    got = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout,
                         integrity=Integrity(None, det))
    alarmed = got["alarm"].any(axis=1)
    assert 0 < alarmed.sum() < 40      # some runs alarm, some do not
    same = np.ones(40, bool) if on_alarm == "none" else ~alarmed
    for key in ("position", "error", "trace_cov", "cost"):
        np.testing.assert_array_equal(got[key][same], ref[key][same])
    if on_alarm == "switch":
        assert not np.array_equal(got["sensor"][alarmed], ref["sensor"][alarmed])


def test_chi2_statistic_is_chi2_and_alarms_at_its_level():
    sc = planar(duration=20.0)
    inputs, tracker, layout, draws = _setup(sc, 100)
    level = 0.05
    res = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, layout=layout,
                         integrity=Integrity(None, Detector("chi2", (0,), level=level)))
    g = res["statistic"][:, 5:]          # past the initial covariance
    assert np.all(np.isfinite(g))
    n, hits = g.size, int(res["alarm"][:, 5:].sum())
    lo, hi = stats.binom.interval(0.999, n, level)
    assert lo <= hits <= hi
    assert stats.kstest(g[:, ::7].ravel(), stats.chi2(2).cdf).pvalue > 1e-3


# --------------------------------------------------------------------------- spoofs

def _spoof(kind, inputs, start=20, **kw):
    steps = inputs.steps
    return Spoof(0, np.array([0]), kind, start, steps, start * inputs.sample_time,
                 kw.get("bias"), kw.get("rate"), kw.get("lag", 0))


def test_superposition_spoofed_minus_clean_is_the_spoof_alone():
    sc = planar()
    inputs, tracker, layout, draws = _setup(sc, 20)
    det = Detector("none", (0,))
    spoof = _spoof("ramp", inputs, rate=np.array([0.7]))
    clean = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout,
                           integrity=Integrity(None, det))
    dirty = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout,
                           integrity=Integrity(spoof, det))
    resp = detection.spoof_response(inputs, tracker, clean["sensor"].astype(np.int64), layout,
                                    Integrity(spoof, det))
    diff = np.linalg.norm(dirty["position"] - clean["position"], axis=2)
    np.testing.assert_allclose(diff, resp["deviation"], rtol=0, atol=1e-9)
    assert resp["deviation"][:, -1].max() > 0.1
    # the statistic's noise-free part: g_spoofed - g_clean is driven by the spoof only
    np.testing.assert_array_equal(np.isnan(dirty["statistic"]), np.isnan(clean["statistic"]))


def test_ramp_noncentrality_grows_as_the_rate_squared():
    sc = planar()
    inputs, tracker, layout, draws = _setup(sc, 5)
    det = Detector("chi2", (0,))
    modes = simulate_batch(inputs, tracker, (0.3, 0.6), 0.2, 0, draws, layout=layout)["sensor"]
    lam = [detection.spoof_response(inputs, tracker, modes.astype(np.int64), layout,
                                    Integrity(_spoof("ramp", inputs, rate=np.array([r])),
                                              det))["lam"] for r in (0.5, 1.0)]
    assert lam[0].max() > 0
    np.testing.assert_allclose(lam[1], 4.0 * lam[0], rtol=1e-9, atol=1e-12)


def test_flip_is_invisible_and_follows_the_flipped_gain_recursion():
    sc = planar(duration=3.0)
    runs = 2000
    inputs, tracker, layout, draws = _setup(sc, runs)
    det = Detector("chi2", (0,), level=0.05)
    flip = Spoof(0, np.array([0, 1]), "flip", 0, inputs.steps, 0.0, None, None)
    clean = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, layout=layout,
                           integrity=Integrity(None, det))
    res = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, layout=layout,
                         integrity=Integrity(flip, det))
    # -r has r's law: the very same alarms (and statistic) as the clean runs
    np.testing.assert_array_equal(res["alarm"], clean["alarm"])
    np.testing.assert_allclose(res["statistic"], clean["statistic"], rtol=1e-9)
    # the plain yardstick (below) flies the same positions
    err, position = _plain_flip(inputs, tracker, draws)
    np.testing.assert_allclose(res["position"][:, -1], position, rtol=0, atol=1e-8)
    # covariance of (e_s, e): e_s the true-reading filter's error, e the flipped one's:
    # e_f = (I - K C) e_s - K v and e_f = e + K C e_s + K v, then e+ = A e_f + w
    a, w = inputs.A, inputs.W
    c = np.asarray(inputs.system.sensors[0].c)
    r = np.asarray(inputs.system.sensors[0].noise)
    pi = np.asarray(inputs.X0, float)
    sig = np.block([[pi, pi], [pi, pi]])
    z = np.zeros((4, 4))
    for _ in range(inputs.steps):
        k = pi @ c.T @ np.linalg.inv(c @ pi @ c.T + r)
        m = np.block([[np.eye(4) - k @ c, z], [k @ c, np.eye(4)]])
        nn = np.vstack([-k, k])
        sig = m @ sig @ m.T + nn @ r @ nn.T
        aa = np.block([[a, z], [z, a]])
        sig = aa @ sig @ aa.T + np.block([[w, w], [w, w]])
        pi = a @ (pi - k @ c @ pi) @ a.T + w
    p_true = sig[4:, 4:]
    np.testing.assert_allclose(res["trace_cov"][0, -1], np.trace(pi), rtol=1e-9)
    emp = np.cov(err.T)
    se = np.sqrt((np.diag(p_true)[:, None] * np.diag(p_true)[None, :] + p_true ** 2) / runs)
    assert np.all(np.abs(emp - p_true) < 5 * se + 1e-12)
    assert np.trace(p_true) > 1.5 * np.trace(pi)   # the flip does mislead the filter


def _plain_flip(inputs, tracker, draws):
    """x - x^ after the last step and the last positions of the GPS-only loop with every
    GPS row flipped, one step at a time with the textbook formulas: a true-reading
    filter x^_s and the attacked one x^, fed -(y - C x^_s)."""
    a, b, w = inputs.A, inputs.B, inputs.W
    sen = inputs.system.sensors[0]
    c, r = np.asarray(sen.c), np.asarray(sen.noise)
    fr, fw = np.linalg.cholesky(r), np.linalg.cholesky(w)
    x = draws.z0 @ np.linalg.cholesky(inputs.X0).T
    xh = np.zeros_like(x)
    xs = np.zeros_like(x)
    pi = np.asarray(inputs.X0, float)
    for k in range(inputs.steps):
        u = tracker.ff[k] - xh @ tracker.K.T
        y = x @ c.T + draws.zv[:, k, :2] @ fr.T
        gain = pi @ c.T @ np.linalg.inv(c @ pi @ c.T + r)
        r_s = y - xs @ c.T
        xh = (xh - r_s @ gain.T) @ a.T + u @ b.T
        xs = (xs + r_s @ gain.T) @ a.T + u @ b.T
        pi = a @ (pi - gain @ c @ pi) @ a.T + w
        x = x @ a.T + u @ b.T + draws.zw[:, k] @ fw.T
    return x - xh, x[:, :2]


def test_reject_under_a_huge_bias_is_a_gps_loss():
    # alpha 0: the only GPS losses are the rejected steps; the yardstick: a jammer of rate
    # 1 from the spoof's start (attack_schedule), no spoof
    sc = planar()
    inputs, tracker, layout, draws = _setup(sc, 10)
    start = 20
    det = Detector("chi2", (0,), level=1e-12, on_alarm="reject")
    spoof = Spoof(0, np.array([0, 1]), "bias", start, inputs.steps, 2.0,
                  np.array([1e6, 1e6]), None)
    rej = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, layout=layout,
                         integrity=Integrity(spoof, det))
    alpha_true = np.where(np.arange(inputs.steps) >= start, 1.0, 0.0)
    jam = simulate_batch(inputs, tracker, GPS_ONLY, 0.0, 0, draws, layout=layout,
                         alpha_true=alpha_true)
    assert rej["alarm"][:, start:].all() and not rej["alarm"][:, :start].any()
    np.testing.assert_allclose(rej["trace_cov"], jam["trace_cov"], rtol=1e-9)
    np.testing.assert_allclose(rej["position"], jam["position"], rtol=0, atol=1e-8)


# --------------------------------------------------------------------------- detect

def test_cusum_arl0_matches_montgomery_and_siegmund():
    for h, table in ((4.0, 168.0), (5.0, 465.0)):
        arl = detection.cusum_arl0(0.5, h)
        assert abs(arl - table) / table < 0.01
        assert abs(detection.siegmund_arl(0.5, h) - arl) / arl < 0.02
    # the one-sided chain against a plain Monte Carlo of the CUSUM on N(1, 1)
    rng = np.random.default_rng(0)
    lengths = []
    for _ in range(4000):
        c, t = 0.0, 0
        while c <= 4.0:
            c = max(0.0, c + rng.standard_normal() + 1.0 - 0.5)
            t += 1
        lengths.append(t)
    se = np.std(lengths) / np.sqrt(len(lengths))
    assert abs(np.mean(lengths) - detection.one_sided_arl(0.5, 4.0, 1.0)) < 4 * se


@pytest.mark.parametrize("kind, det", [
    ("bias", Detector("chi2", (0,), level=0.02)),
    ("ramp", Detector("chi2", (0,), level=0.02)),
    ("bias", Detector("cusum", (0,), drift=0.5, threshold=4.0)),
    ("ramp", Detector("cusum", (0,), drift=0.5, threshold=4.0)),
])
def test_detect_equals_the_monte_carlo_share(kind, det):
    sc = planar(duration=4.0)
    runs = 400
    inputs, tracker, layout, draws = _setup(sc, runs)
    start = 10
    spoof = _spoof(kind, inputs, start=start, bias=np.array([1.5]), rate=np.array([1.0]))
    integ = Integrity(spoof, det)
    pol = (0.3, 0.6)
    mc = simulate_batch(inputs, tracker, pol, 0.2, 0, draws, layout=layout, integrity=integ)
    first = np.cumsum(mc["alarm"][:, start:], axis=1) > 0
    share = first.mean(axis=0)
    resp = detection.spoof_response(inputs, tracker, mc["sensor"].astype(np.int64), layout,
                                    integ)
    if det.kind == "chi2":
        exact = detection.chi2_first_alarm(resp["lam"], resp["rows"], det.level, start)
    else:
        exact = detection.cusum_first_alarm(resp["shift"], det.drift, det.threshold, start)
    exact = exact.mean(axis=0)[start:]
    for k in (4, 14, 29):
        lo, hi = stats.binom.interval(0.999, runs, exact[k])
        assert lo / runs <= share[k] <= hi / runs, (k, share[k], exact[k])
    assert exact[29] > 0.3
