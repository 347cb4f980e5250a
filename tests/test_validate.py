"""``securetrack validate``: a short summary by default (the plant with its discretised A
and B, sensors, attacker, grid, what each command does), ``--full`` for every key; a plant
whose mode no input reaches is refused in one line naming its states, by validate and by
simulate before any work (never a solver's own message)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import yaml

from clikit import run
from securetrack_cli.model.linalg import unstabilisable_states
from securetrack_cli.scenario.load import load_config, parse_config

from test_own_scenario import ROOT

FIXED_WING = ROOT / "configs" / "fixed-wing.yaml"


def _pbh_unstabilisable(a, b) -> bool:
    """Independent test: some eigenvalue |lambda| >= 1 with rank [A - lambda I, B] < n."""
    n = a.shape[0]
    for lam in np.linalg.eigvals(a):
        if abs(lam) >= 1 - 1e-9:
            m = np.hstack([a - lam * np.eye(n), b])
            if np.linalg.matrix_rank(m, tol=1e-8) < n:
                return True
    return False


def _no_climb(tmp_path):
    data = yaml.safe_load(FIXED_WING.read_text(encoding="utf-8"))
    data["plant"]["B"] = [[0, 0], [0, 0], [0, 0], [1, 0], [0, 1], [0, 0]]  # alt: no input
    data["simulation"]["weights"]["input"] = 1.0
    path = tmp_path / "no-climb.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def test_the_default_is_short_and_shows_the_discretised_plant(capsys):
    rc, out, err = run(capsys, "validate", FIXED_WING)
    assert rc == 0, err
    lines = out.splitlines()
    assert len(lines) <= 32 and lines[-1].endswith("ok (the whole resolved scenario: --full)")
    # A and B as scipy's zero-order hold gives them (4 significant digits printed)
    pc = load_config(FIXED_WING).plant_config
    ac, bc = np.array(pc.a, float), np.array(pc.b, float)
    aug = np.zeros((9, 9))
    aug[:6, :6], aug[:6, 6:] = ac, bc
    phi = scipy.linalg.expm(aug * 0.1)
    rows = [line.split("[", 1)[1].rstrip("]") for line in lines if "(discretised)" in line
            or line.startswith(" " * 20 + "[")]
    printed = [[float(x) for x in r.split()] for r in rows]
    np.testing.assert_allclose(printed[:6], phi[:6, :6], rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(printed[6:], phi[:6, 6:], rtol=1e-3, atol=1e-12)
    assert "  sweep: " in out and "  optimize: " in out and "  simulate: " in out
    assert "p = P(gps → vo_camera)" in out and "north [m]" in out


def test_full_prints_the_resolved_scenario(capsys):
    rc, out, err = run(capsys, "validate", FIXED_WING, "--full")
    assert rc == 0, err
    assert parse_config(yaml.safe_load(out)) == load_config(FIXED_WING)


def test_a_mode_no_input_reaches_is_refused_naming_its_states(tmp_path, capsys):
    cfg = _no_climb(tmp_path)
    scenario = load_config(cfg)
    plant = scenario.plant()
    assert _pbh_unstabilisable(plant.a, plant.b)
    assert unstabilisable_states(plant.a, plant.b, plant.states) == ["alt", "v_climb"]
    for args in (["validate", cfg], ["simulate", cfg, "-o", tmp_path / "s.h5", "-q"]):
        rc, out, err = run(capsys, *args)
        assert rc == 2 and len(err.strip().splitlines()) == 1, err
        assert "not stabilisable" in err and "alt, v_climb" in err, err
        assert "finite solution" not in err
    assert not (tmp_path / "s.h5").exists()


@pytest.mark.parametrize("seed", range(20))
def test_stabilisability_agrees_with_the_pbh_test(seed):
    """Random plants with a hidden uncontrollable block (stable or not): the named states
    are empty exactly when the PBH test finds every unstable mode reachable."""
    rng = np.random.default_rng(seed)
    n, m = 4, 1
    a = rng.normal(size=(n, n)) * 0.6
    b = rng.normal(size=(n, m))
    # make states 2, 3 unreachable: zero their input and their coupling from states 0, 1
    b[2:] = 0.0
    a[2:, :2] = 0.0
    if seed % 2:  # half the cases: the hidden block stable
        a[2:, 2:] *= 0.3 / max(1e-9, np.max(np.abs(np.linalg.eigvals(a[2:, 2:]))))
    t = np.linalg.qr(rng.normal(size=(n, n)))[0] if seed % 3 == 0 else np.eye(n)
    a, b = t @ a @ t.T, t @ b
    named = unstabilisable_states(a, b)
    assert bool(named) == _pbh_unstabilisable(a, b)


def test_the_summary_names_the_spoof_the_detector_and_the_flight(capsys, tmp_path):
    """What simulate and detect will fly is in the short summary: the spoof's kind, sensor,
    states and window, the detector's test and reaction, a non-default controller and
    estimator."""
    data = yaml.safe_load((ROOT / "configs" / "nonlinear-demo.yaml").read_text(encoding="utf-8"))
    data["simulation"].update(
        controller="trajectory", estimator="ekf",
        spoof={"sensor": "gps", "kind": "ramp", "states": ["x"], "start": 20.0, "stop": 40.0,
               "rate": [0.5]},
        detector={"type": "cusum", "sensors": ["gps"], "drift": 0.5, "threshold": 4.0,
                  "on_alarm": "switch", "hold": 3.0})
    path = tmp_path / "spoofed.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 0, err
    assert len(out.splitlines()) <= 34
    assert "spoof: ramp on gps x from 20 s to 40 s" in out
    assert "detector: cusum on gps (drift 0.5, threshold 4), on alarm switch (hold 3 s)" in out
    assert "flown by trajectory + ekf on the nonlinear plant" in out
    assert "detect: refuses it (simulation.detector.on_alarm: switch" in out


@pytest.mark.parametrize("spoof, says", [
    ({"kind": "stealthy", "level": 0.02}, ("stealthy at level 0.02", "detect: refuses it")),
    ({"kind": "bias", "states": ["x"], "bias": [2.0]}, ("bias x 2",
                                                         "detect: its exact detection")),
])
def test_the_summary_says_each_spoof_kind_and_what_detect_does(capsys, tmp_path, spoof, says):
    """Each spoof kind is named by its own parameters (a stealthy spoof by its level, not
    as another kind), and the detector line says whether detect computes its figures or
    refuses the scenario (detect's own check)."""
    text = yaml.safe_dump({"name": "s", "simulation": {
        "spoof": dict({"sensor": "gps", "start": 5.0}, **spoof),
        "detector": {"type": "chi2", "sensors": ["gps"], "false_alarm": 0.01}}})
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 0, err
    for words in says:
        assert words in out, out
    assert "reversed" not in out


def _pbh_undetectable(a, c) -> bool:
    """Independent test: some eigenvalue |lambda| >= 1 with rank [A - lambda I; C] < n."""
    n = a.shape[0]
    for lam in np.linalg.eigvals(a):
        if abs(lam) >= 1 - 1e-9:
            if np.linalg.matrix_rank(np.vstack([a - lam * np.eye(n), c]), tol=1e-8) < n:
                return True
    return False


def test_the_summary_names_what_a_sensor_alone_cannot_see(capsys, tmp_path):
    """A camera reading the altitude only (beside the always-on baro) leaves the horizontal
    double integrators unseen: named, and agreeing with a PBH test of (A, C_camera; C_baro)."""
    data = yaml.safe_load(FIXED_WING.read_text(encoding="utf-8"))
    data["sensors"][1]["measured"] = ["alt"]
    path = tmp_path / "alt-camera.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 0, err
    line = next(x for x in out.splitlines() if x.startswith("detectable alone:"))
    assert "gps (with baro) sees every unstable mode" in line
    assert line.endswith("vo_camera (with baro) misses north, east")  # the eigenvectors of lambda = 1
    system = parse_config(data).system()
    a = parse_config(data).plant().a
    c = {s.name: np.asarray(s.c, float) for s in system.sensors}
    assert _pbh_undetectable(a, np.vstack([c["vo_camera"], c["baro"]]))
    assert not _pbh_undetectable(a, np.vstack([c["gps"], c["baro"]]))


def test_the_boat_reads_in_its_own_words(isolated, capsys):
    """tests/data/boat.yaml: validate names every spoof parameter (a ramp's rate in its
    state's unit), and an unknown --policy lists the scenario's policies."""
    boat = ROOT / "tests" / "data" / "boat.yaml"
    rc, out, err = run(capsys, "validate", boat)
    assert rc == 0, err
    assert ("spoof: ramp on gnss north from 30 s to the end; rate north 0.3 m/s "
            "(offset 0 at 30 s)") in out
    assert "detector: chi2 on gnss (level 0.01), on alarm switch (hold 5 s)" in out
    rc, out, err = run(capsys, "simulate", boat, "--policy", "lidar", "-o", "s.h5")
    assert rc == 2 and "use optimal, gnss, lidar_slam, periodic" in err, err
