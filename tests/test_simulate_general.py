"""simulate on general scenarios: per-sensor C, always-on sensors, bursty and noise
jamming, N selectable sensors, generic linear plants; and the paper scenario as the
paper-only simulator ran it (a stored baseline)."""
import dataclasses
import sys
from pathlib import Path

import numpy as np
from securetrack_cli.scenario.load import with_updates
import pytest

from securetrack_cli.bound import solve as bound
from securetrack_cli.model import chain
from securetrack_cli.scenario import load
from securetrack_cli.model import quadrotor as model
from securetrack_cli.simulation import montecarlo as sm
from securetrack_cli.simulation.inputs import (SensorLayout, SimulationInputs, as_policy, draw_runs,
                                              mode_paths, mode_paths_compiled)
from securetrack_cli.simulation.plain import filter_covariances, paper_layout, simulate_plain
from securetrack_cli.simulation.tracker import Tracker
from securetrack_cli.model.system import Attack, Plant, Sensor, System
from securetrack_cli.workflows.parallel import chunk_mapper

DATA = Path(__file__).with_name("data")
KEYS = ("position", "error", "trace_cov", "sensor", "attack", "cost")


# ------------------------------------------------------------------ the paper, bit for bit


def _baseline_cases():
    sys.path.insert(0, str(DATA))
    try:
        import make_simulate_baseline as mb
    finally:
        sys.path.pop(0)
    return mb


def _case_inputs(mb, duration, overrides):
    scen = load.default_scenario()
    scen = with_updates(scen, simulation=dataclasses.replace(scen.simulation, duration=duration))
    inputs = SimulationInputs.from_scenario(scen)
    if not overrides:
        return inputs
    mats = scen.matrices()
    kw = {k: v for k, v in overrides.items() if k in ("W", "V1", "V2", "X0", "Q", "R")}
    return SimulationInputs.from_matrices(
        A=mats["A"], B=mats["B"], C=mats["C"], **{"W": mats["W"], "V1": mats["V1"],
                                                 "V2": mats["V2"], "X0": mats["X0"],
                                                 "Q": inputs.Q, "R": inputs.R, **kw},
        params=inputs.params, sample_time=inputs.sample_time, center=inputs.center,
        radius=inputs.radius, period=overrides.get("period", inputs.period), duration=duration)


@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_paper_scenario_equals_the_paper_only_baseline(case):
    """The default scenario through the general code against the arrays the paper-only
    simulator wrote (tests/data/simulate_baseline.npz, by tests/data/make_simulate_baseline.py
    at commit 98ca2dd): linear (4 and 2 policies, D = 2 and 0, chunked and not) and
    nonlinear. Sensor and attack paths, time and reference are identical; the float
    trajectories agree to rounding (the compiled kernel sums in another order): measured
    <= 4e-15 relative to each array's largest value; asserted 1e-12."""
    mb = _baseline_cases()
    duration, overrides, policies, alpha, wait, runs, seed, plant, chunk = mb.CASES[case]
    base = np.load(DATA / "simulate_baseline.npz")
    res = sm.run_policies(_case_inputs(mb, duration, overrides), policies, alpha, wait, runs,
                          seed, plant=plant, chunk_runs=chunk)
    assert np.array_equal(res.time, base[f"{case}/time"])
    assert np.array_equal(res.reference, base[f"{case}/reference"])
    for name, pr in res.policies.items():
        for key in KEYS:
            want = base[f"{case}/{name}/{key}"]
            got = getattr(pr, key)
            assert got.dtype == want.dtype and got.shape == want.shape, (name, key)
            if key in ("sensor", "attack"):
                assert np.array_equal(got, want), (name, key)
            else:
                scale = np.max(np.abs(want))
                assert np.max(np.abs(got - want)) <= 1e-12 * scale, (name, key)
        # J_bound: today's compiled bound is not the baseline's solver: equal to 1e-10
        assert pr.J_bound == pytest.approx(float(base[f"{case}/{name}/J_bound"]), rel=1e-10)


# ------------------------------------------------------------------ general scenarios

TS = 0.1


def double_integrator(attack=None, camera_wait=0, imu=True, third=False, gps_jam="loss"):
    """A planar double integrator (x, y, vx, vy; inputs the accelerations), GPS reading
    position and velocity (jammed), a camera reading position, an IMU reading the
    velocities always on (jam noise), optionally a third selectable sensor (beacon)."""
    a1 = np.array([[1.0, TS], [0.0, 1.0]])
    b1 = np.array([[0.5 * TS ** 2], [TS]])
    a = np.kron(np.eye(2), a1)[[0, 2, 1, 3]][:, [0, 2, 1, 3]]
    b = np.kron(np.eye(2), b1)[[0, 2, 1, 3]]
    states = ("x", "y", "vx", "vy")
    plant = Plant(a, b, TS, states)
    eye = np.eye(4)
    sensors = [Sensor("gps", eye, np.diag([2.0, 2.0, 0.1, 0.1]), jam=gps_jam),
               Sensor("camera", eye[:2], 4.0 * np.eye(2), wait=camera_wait)]
    if third:
        sensors.append(Sensor("beacon", eye[:1], np.eye(1) * 0.5, jam="noise", wait=1))
    if imu:
        sensors.append(Sensor("imu", eye[2:], 0.05 * np.eye(2), jam="noise", always_on=True))
    w = np.diag([1e-2, 1e-2, 1e-1, 1e-1])
    system = System(a, w, tuple(sensors), attack or Attack())
    return plant, system


def di_inputs(duration=20.0, **kw):
    plant, system = double_integrator(**kw)
    return SimulationInputs(plant, system, X0=np.eye(4), Q=np.diag([1.0, 1.0, 0.1, 0.1]),
                            R=0.1 * np.eye(2), reference_states=("x", "y"),
                            center=(0.0, 0.0), radius=5.0, period=20.0, duration=duration)


BURSTY = Attack(model="bursty", correlation=0.7, inflation=25.0)


@pytest.mark.parametrize("kw,policy", [
    (dict(attack=BURSTY, camera_wait=2), (0.3, 0.5)),
    (dict(attack=BURSTY, camera_wait=1, gps_jam="noise"), (0.6, 0.4)),
    (dict(attack=BURSTY, camera_wait=2, third=True),
     [[0.5, 0.3, 0.2], [0.4, 0.1, 0.5], [0.25, 0.25, 0.5]]),
])
def test_batched_equals_plain_loop_on_general_scenarios(kw, policy):
    """Bursty jamming, per-sensor C, an always-on IMU jammed with noise, a camera wait;
    2 and 3 selectable sensors: the batched loop against the plain per-run loop (its own
    chain sampling, its own stacking of C_r, R_r per step)."""
    inputs = di_inputs(**kw)
    layout = SensorLayout.build(inputs.system, wait=kw["camera_wait"])
    draws = draw_runs(3, 12, [0, 5, 6, 11], 4, layout.b_max, inputs.steps)
    tracker = Tracker.build(inputs)
    fast = sm.simulate_batch(inputs, tracker, policy, 0.4, kw["camera_wait"], draws)
    slow = simulate_plain(inputs, policy, 0.4, kw["camera_wait"], draws)
    assert np.array_equal(fast["attack"], slow["attack"])
    assert np.array_equal(fast["sensor"], slow["sensor"])
    # every kind of mode occurs: both jam states, waiting and measuring phases
    assert 0.1 < fast["attack"].mean() < 0.9
    assert len(np.unique(fast["sensor"])) == layout.n_modes
    for key in ("position", "error", "trace_cov", "cost"):
        assert np.allclose(fast[key], slow[key], rtol=1e-10, atol=1e-10), key


def test_layout_of_the_paper_is_eq5():
    """Paper sensors: modes 1 (GPS), 2 (GPS jammed, nothing), 3..D+2 (camera waiting,
    nothing), D+3 (camera measuring); and sample_phases + the layout reproduce
    chain.sample_modes exactly for random (p, q, D)."""
    rng = np.random.default_rng(8)
    c = np.eye(12)[:6]
    for wait in (0, 1, 3):
        lay = paper_layout(c, np.eye(6), 4 * np.eye(6), wait)
        assert lay.n_modes == wait + 3 and set(lay.patterns) == {1, wait + 3}
        assert np.array_equal(lay.patterns[1].r, np.eye(6))
        assert np.array_equal(lay.patterns[wait + 3].r, 4 * np.eye(6))
        for p, q in ((0.3, 0.6), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.05, 0.97)):
            attack = rng.random((20, 80)) < 0.35
            switch = rng.random((20, 80))
            s, ph = chain.sample_phases([[1 - p, p], [q, 1 - q]], lay.waits, switch)
            assert np.array_equal(lay.modes(s, ph, attack),
                                  chain.sample_modes(p, q, wait, attack, switch))


def _plain_phases(policy, waits, switch):
    """The switching rule of chain.sample_phases, one run and one step at a time."""
    runs, steps = switch.shape
    sensor = np.zeros((runs, steps), int)
    phase = np.zeros((runs, steps), int)
    for i in range(runs):
        s, ph = 0, 0
        for k in range(1, steps):
            if ph == waits[s]:
                acc, nxt = 0.0, s
                for j in range(len(waits)):
                    if j != s:
                        acc += policy[s][j]
                        if switch[i, k] < acc:
                            nxt = j
                            break
                s, ph = nxt, 0
            else:
                ph += 1
            sensor[i, k], phase[i, k] = s, ph
    return sensor, phase


def test_three_sensor_phases_match_a_plain_loop_and_the_switching_law():
    rng = np.random.default_rng(2)
    P = np.array([[0.2, 0.5, 0.3], [0.6, 0.3, 0.1], [0.1, 0.1, 0.8]])
    waits = (0, 2, 1)
    switch = rng.random((40, 300))
    s, ph = chain.sample_phases(P, waits, switch)
    ps, pph = _plain_phases(P, waits, switch)
    assert np.array_equal(s, ps) and np.array_equal(ph, pph)
    # empirical switching frequencies after measuring phases ~ P (binomial 5 s.e.)
    big = rng.random((400, 400))
    s, ph = chain.sample_phases(P, waits, big)
    at_meas = ph[:, :-1] == np.asarray(waits)[s[:, :-1]]
    for i in range(3):
        frm = at_meas & (s[:, :-1] == i)
        nxt = s[:, 1:][frm]
        for j in range(3):
            est = np.mean(nxt == j)
            se = np.sqrt(P[i, j] * (1 - P[i, j]) / nxt.size)
            assert abs(est - P[i, j]) < 5 * se + 1e-12, (i, j)
    # waiting phases never switch
    waiting = ~at_meas
    assert np.array_equal(s[:, 1:][waiting], s[:, :-1][waiting])
    assert np.array_equal(ph[:, 1:][waiting], ph[:, :-1][waiting] + 1)


@pytest.mark.parametrize("alpha,c", [(0.3, 0.8), (0.6, 0.5), (0.1, 0.95)])
def test_bursty_jam_rate_and_memory(alpha, c):
    """Stationary jam rate alpha, P(jam | jam) = alpha + c (1 - alpha) and
    P(jam | clear) = alpha (1 - c), within 5 standard errors (the rate's s.e. inflated by
    (1 + c) / (1 - c) for the chain's correlation c)."""
    rng = np.random.default_rng(int(alpha * 100 + c * 10))
    runs, steps = 400, 500
    a = chain.sample_jam(rng.random((runs, steps)), alpha, c)
    se_rate = np.sqrt(alpha * (1 - alpha) / (runs * steps) * (1 + c) / (1 - c))
    assert abs(a.mean() - alpha) < 5 * se_rate
    assert abs(a[:, 0].mean() - alpha) < 5 * np.sqrt(alpha * (1 - alpha) / runs)
    prev, nxt = a[:, :-1], a[:, 1:]
    for cond, want in ((prev, alpha + c * (1 - alpha)), (~prev, alpha * (1 - c))):
        est = nxt[cond].mean()
        assert abs(est - want) < 5 * np.sqrt(want * (1 - want) / cond.sum()), (want, est)


def test_bursty_with_zero_correlation_is_bernoulli_exactly():
    u = np.random.default_rng(5).random((30, 200))
    for alpha in (0.0, 0.17, 0.5, 0.93, 1.0):
        assert np.array_equal(chain.sample_jam(u, alpha, 0.0), u < alpha)
    # through the whole Monte Carlo: bursty c = 0 gives the Bernoulli scenario's arrays
    one = sm.run_policies(di_inputs(duration=8, attack=Attack()), {"m": (0.4, 0.5)}, 0.3, 1,
                          runs=6, seed=4)
    two = sm.run_policies(di_inputs(duration=8, attack=Attack(model="bursty", correlation=0.0)),
                          {"m": (0.4, 0.5)}, 0.3, 1, runs=6, seed=4)
    for key in KEYS:
        assert np.array_equal(getattr(one.policies["m"], key), getattr(two.policies["m"], key))


def test_common_random_numbers_and_chunking_on_a_bursty_scenario():
    inputs = di_inputs(duration=10, attack=BURSTY, camera_wait=2)
    pol = {"gps": (0.0, 1.0), "mixed": (0.3, 0.5), "camera": (1.0, 0.0)}
    one = sm.run_policies(inputs, pol, 0.4, 2, runs=20, seed=9, chunk_runs=20)
    two = sm.run_policies(inputs, pol, 0.4, 2, runs=20, seed=9, chunk_runs=6, map_chunks=chunk_mapper(2))
    from joblib import parallel_config

    with parallel_config(backend="loky"):   # worker processes instead of threads
        three = sm.run_policies(inputs, pol, 0.4, 2, runs=20, seed=9, chunk_runs=7, map_chunks=chunk_mapper(2))
    att = one.policies["gps"].attack
    assert 0.2 < att.mean() < 0.6
    for name in pol:
        assert np.array_equal(one.policies[name].attack, att)            # same jam path
        assert np.array_equal(one.policies[name].position[:, 0], one.policies["gps"].position[:, 0])
        for key in KEYS:
            assert np.array_equal(getattr(one.policies[name], key),
                                  getattr(two.policies[name], key)), (name, key)
            assert np.array_equal(getattr(one.policies[name], key),
                                  getattr(three.policies[name], key)), (name, key)
    # the jam is bursty: runs of jammed steps are longer than Bernoulli's 1 / (1 - alpha)
    prev, nxt = att[:, :-1], att[:, 1:]
    assert nxt[prev].mean() > 0.7


def test_noise_jamming_with_inflation_one_is_no_jamming():
    """jam: noise with inflation 1 leaves R unchanged: the filter is that of alpha = 0."""
    kw = dict(duration=8, attack=Attack(model="bursty", correlation=0.5, inflation=1.0),
              gps_jam="noise", camera_wait=1)
    jammed = sm.run_policies(di_inputs(**kw), {"m": (0.4, 0.5)}, 0.6, 1, runs=5, seed=2)
    clear = sm.run_policies(di_inputs(**kw), {"m": (0.4, 0.5)}, 0.0, 1, runs=5, seed=2)
    assert jammed.policies["m"].attack.mean() > 0.3 and not clear.policies["m"].attack.any()
    # same sensor switches (the switch uniforms) and the same covariances
    assert np.array_equal(jammed.policies["m"].trace_cov, clear.policies["m"].trace_cov)
    assert np.array_equal(jammed.policies["m"].position, clear.policies["m"].position)


def test_generic_plants_track_the_circle():
    """A double integrator flies the 5 m circle (RMS error after 10 s well below the
    radius) on x, y; the scalar plant x+ = 1.2 x + u with two sensors runs too."""
    res = sm.run_policies(di_inputs(duration=30, attack=BURSTY, camera_wait=1),
                          {"m": (0.3, 0.5)}, 0.3, 1, runs=10, seed=1)
    row = sm.policy_summaries(res.time, res.policies)[0]
    assert res.policies["m"].position.shape == (10, 301, 2) and res.reference.shape == (301, 2)
    assert np.allclose(np.hypot(*res.reference.T), 5.0)
    assert row["rms_error_settled"] < 1.5 and row["diverged_runs"] == 0
    # scalar: the circle needs 2 states; a 2-state plant of two unstable scalars
    a = np.diag([1.2, 1.1])
    plant = Plant(a, np.eye(2), 0.5, ("p1", "p2"))
    system = System(a, 0.1 * np.eye(2), (Sensor("s1", np.eye(2), 0.2 * np.eye(2), jam="loss"),
                                         Sensor("s2", np.eye(2)[:1], np.eye(1))))
    inputs = SimulationInputs(plant, system, np.eye(2), np.eye(2), np.eye(2),
                              reference_states=("p1", "p2"), center=(1.0, 2.0), radius=1.0,
                              period=10.0, duration=20.0)
    res = sm.run_policies(inputs, {"s1": (0.0, 1.0), "mix": (0.5, 0.5)}, 0.2, 0, runs=8, seed=3)
    assert all(np.all(np.isfinite(r.position)) for r in res.policies.values())
    # J_bound: S1 alone sees both unstable states, jammed 20 %: finite (0.2 < 1/1.2^2)
    assert 0 < res.policies["s1"].J_bound < np.inf


def test_nonlinear_needs_the_quadrotor():
    inputs = di_inputs(duration=2)
    with pytest.raises(ValueError, match="only for the quadrotor"):
        sm.run_policies(inputs, {"m": (0.3, 0.5)}, 0.2, 0, runs=2, seed=1, plant="nonlinear")


def test_policy_validation():
    inputs = di_inputs(duration=2, third=True)
    with pytest.raises(ValueError, match="2 selectable"):
        sm.run_policies(inputs, {"m": (0.3, 0.5)}, 0.2, 0, runs=2, seed=1)
    with pytest.raises(ValueError, match="sum to 1"):
        sm.run_policies(inputs, {"m": np.full((3, 3), 0.5)}, 0.2, 0, runs=2, seed=1)
    with pytest.raises(ValueError, match="closed class"):   # {S1} and {S2, S3} never meet
        sm.run_policies(inputs, {"m": [[1, 0, 0], [0, 0.5, 0.5], [0, 0.5, 0.5]]}, 0.2, 0,
                        runs=2, seed=1)
    res = sm.run_policies(inputs, {"m": [[0, 1, 0], [0, 0, 1], [1, 0, 0]]}, 0.2, 0, runs=2,
                          seed=1)
    assert np.isnan(res.policies["m"].p) and res.policies["m"].policy.shape == (3, 3)


@pytest.mark.parametrize("p,q,alpha,wait", [(0.3, 0.5, 0.4, 2), (0.0, 1.0, 0.3, 0),
                                            (0.8, 0.2, 0.6, 1)])
def test_trace_below_the_general_bound_on_a_bursty_scenario(p, q, alpha, wait):
    """Steady mean tr(Pi_k) <= J_est (eq. 22) within Monte Carlo error with bursty jamming,
    per-sensor C and an always-on sensor: the bound must hold there too, and be as close
    as the paper's test asks (mean >= 0.99 J - 5 s.e.). Measured at these three points:
    mean / J = 0.972-0.973, s.e. / J = 0.004-0.006 (the Jensen gap of eq. 22 is wider
    here than on the paper's scenario: about 1 % with bursts alone or with the 25-fold
    noise inflation alone, 2.7 % with both)."""
    inputs = di_inputs(duration=60, attack=BURSTY, camera_wait=wait)
    j = bound.j_est_points(inputs.system, wait, alpha, np.array([p]), np.array([q]),
                           1e-9, 100_000)[0]
    lay = SensorLayout.build(inputs.system, wait)
    runs, steps = 200, inputs.steps
    d = draw_runs(1, runs, range(runs), 4, lay.b_max, steps)
    modes, _ = mode_paths(inputs, lay, as_policy((p, q), 2), alpha, d)
    tr = filter_covariances(inputs.A, inputs.W, inputs.X0, modes, lay)
    per_run = tr[:, steps // 2 + 1:].mean(axis=1)
    mean, se = per_run.mean(), per_run.std(ddof=1) / np.sqrt(runs)
    assert np.isfinite(j)
    assert mean <= j + 3 * se + 1e-9 * j
    assert mean >= 0.99 * j - 5 * se   # and not vacuous


def test_batched_equals_plain_on_a_dense_system_that_does_not_decouple():
    """Random coupled 5-state plant, sensors with dense C rows and correlated R, bursty
    jamming with noise inflation, an always-on sensor: the kernel's block handling has a
    single block here; against the plain loop."""
    rng = np.random.default_rng(12)
    n = 5
    a = rng.standard_normal((n, n)) * 0.35 + 0.6 * np.eye(n)
    b = rng.standard_normal((n, 2))
    names = tuple(f"s{i}" for i in range(n))
    spd = lambda k: (lambda m: m @ m.T + 0.5 * np.eye(k))(rng.standard_normal((k, k)))  # noqa: E731
    sensors = (Sensor("a", rng.standard_normal((3, n)), spd(3), jam="noise"),
               Sensor("b", rng.standard_normal((2, n)), spd(2), wait=1),
               Sensor("c", rng.standard_normal((1, n)), spd(1), jam="loss", always_on=True))
    system = System(a, spd(n) * 0.1, sensors, Attack("bursty", correlation=0.6, inflation=9.0))
    inputs = SimulationInputs(Plant(a, b, 0.2, names), system, spd(n), np.eye(n), np.eye(2),
                              reference_states=("s0", "s2", "s4"), center=(1.0, 0.0, 2.0),
                              radius=2.0, period=8.0, duration=12.0)
    lay = SensorLayout.build(system, 1)
    assert len(sm._covariance_blocks(n, [a, system.w, inputs.X0],
                                     list(lay.patterns.values()))) == 1
    draws = draw_runs(7, 5, range(5), n, lay.b_max, inputs.steps)
    fast = sm.simulate_batch(inputs, Tracker.build(inputs), (0.4, 0.3), 0.5, 1, draws)
    slow = simulate_plain(inputs, (0.4, 0.3), 0.5, 1, draws)
    assert len(np.unique(fast["sensor"])) == lay.n_modes
    for key in KEYS:
        assert np.allclose(fast[key], slow[key], rtol=1e-10, atol=1e-10), key


def test_from_scenario_uses_the_scenarios_plant_system_and_reference_states():
    """A general scenario (plant() / system() not the paper's) with simulation.states."""
    from types import SimpleNamespace

    plant, system = double_integrator(attack=BURSTY, camera_wait=1)
    scen = SimpleNamespace(
        plant=lambda: plant, system=lambda: system, initial=0.5 * np.eye(4),
        matrices=lambda: {"A": plant.a, "B": plant.b, "W": system.w, "X0": 0.5 * np.eye(4)},
        simulation=SimpleNamespace(center=(1.0, 2.0, 30.0), radius=3.0, period=30.0,
                                   duration=5.0, Q=np.eye(4), R=np.eye(2), states=("y", "x")))
    inp = SimulationInputs.from_scenario(scen)
    assert inp.plant is plant and inp.system is system and inp.steps == 50
    assert np.array_equal(inp.X0, 0.5 * np.eye(4))  # the scenario's initial covariance
    assert inp.reference_states == ("y", "x") and inp.center == (1.0, 2.0)
    assert inp.position_index == (1, 0) and inp.velocity_index == (3, 2)
    assert inp.params is None and inp.system.paper_matrices() is None     # not the paper's structure
    res = sm.run_policies(inp, {"m": (0.5, 0.5)}, 0.3, 1, runs=2, seed=1)
    ref = res.reference
    assert np.allclose(np.hypot(ref[:, 0] - 1.0, ref[:, 1] - 2.0), 3.0)
    j = bound.j_est_matrices(system, as_policy((0.5, 0.5), 2)[None], alpha=0.3, wait=1)[0]
    assert np.isfinite(j) and res.policies["m"].J_bound == j


def test_cli_nonlinear_on_a_generic_plant_is_a_usage_error(tmp_path, capsys):
    """`--plant nonlinear` with a `plant:` scenario: one line, exit 2, nothing written."""
    from clikit import run

    text = ("name: generic\nplant:\n  A: [[1.0, 0.1], [0.0, 1.0]]\n  B: [[0.0], [0.1]]\n"
            "  states: [x, vx]\nsensors:\n  - name: gps\n    measured: [x]\n    noise: 1.0\n"
            "    jam: loss\n  - name: camera\n    measured: [x]\n    noise: 4.0\n"
            "simulation:\n  reference:\n    states: [x, vx]\n")
    load.loads_config(text)  # a valid general scenario: a parse error fails the test
    cfg = tmp_path / "generic.yaml"
    cfg.write_text(text)
    out = tmp_path / "out.h5"
    rc, _out, err = run(capsys, "simulate", cfg, "--alpha", "0.2", "--wait", "0", "--policy",
                        "gps", "--plant", "nonlinear", "--runs", "2", "-q", "-o", out)
    err = err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "nonlinear" in err[0] and "quadrotor" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("kw,wait", [(dict(attack=BURSTY, camera_wait=2), 2),
                                     (dict(attack=Attack(), camera_wait=1, third=True), 1),
                                     (dict(attack=Attack(), imu=False, gps_jam="noise"), 0)])
def test_layout_numbering_and_measurements_equal_the_chain_modes(kw, wait):
    """simulate's mode numbering is chain.chain_modes' order and each mode's stacked
    (C_r, R_r) is chain.mode_measurement's (the bound's), built independently."""
    _, system = double_integrator(**kw)
    lay = SensorLayout.build(system, wait)
    modes = chain.chain_modes(system, wait)
    assert lay.n_modes == len(modes)
    for r, md in enumerate(modes, start=1):
        jam = max(md.jam, 0)
        assert lay.code[md.sensor][md.phase, jam] == r
        c, rr = chain.mode_measurement(system, md, wait)
        if c.shape[0] == 0:
            assert r not in lay.patterns
        else:
            assert np.array_equal(lay.patterns[r].c, c) and np.array_equal(lay.patterns[r].r, rr)


@pytest.mark.parametrize("kw,policy,wait", [
    (dict(attack=BURSTY, camera_wait=2), (0.3, 0.5), 2),
    (dict(attack=Attack(), camera_wait=1, third=True),
     [[0.5, 0.3, 0.2], [0.4, 0.1, 0.5], [0.25, 0.25, 0.5]], 1),
    (dict(attack=Attack(model="bursty", correlation=0.0)), (1.0, 1.0), 0),
])
def test_compiled_sampling_equals_the_numpy_sampling(kw, policy, wait):
    """simkernel.sample_paths (used by simulate_batch) draws exactly chain.sample_jam +
    chain.sample_phases + the layout's numbering from the same uniforms."""
    inputs = di_inputs(duration=30, **kw)
    lay = SensorLayout.build(inputs.system, wait)
    draws = draw_runs(4, 30, range(30), 4, lay.b_max, inputs.steps)
    P = as_policy(policy, inputs.system.n_selectable)
    m1, a1 = mode_paths(inputs, lay, P, 0.35, draws)
    m2, a2 = mode_paths_compiled(inputs, lay, P, 0.35, draws)
    assert np.array_equal(m1, m2) and np.array_equal(a1, a2)
    assert len(np.unique(m1)) == lay.n_modes
