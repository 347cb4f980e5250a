"""`securetrack show FILE --json`: one JSON document with the provenance, the optimum for
every (D, alpha) and the simulate summaries, checked against the file read with plain
h5py; errors stay one line on stderr with nothing on stdout."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import yaml


from clikit import GRID, assert_one_line_error, run, write

CONFIG = ("name: tiny\nwait: [0, 1]\nalpha: [0.0, 0.5, 1.0]\n" + GRID
          + "simulation: {runs: 4, duration: 12.0}\n")


pytestmark = pytest.mark.usefixtures("isolated")


def _strict(text: str):
    """json.loads refusing NaN / Infinity (not JSON, though Python would write them)."""
    def bad(token):
        raise AssertionError(f"non-JSON constant {token}")
    return json.loads(text, parse_constant=bad)


def _show(capsys, *args) -> dict:
    rc, out, err = run(capsys, "show", *args, "--json")
    assert rc == 0, err
    return _strict(out)


def _none_if_not_finite(x):
    return float(x) if np.isfinite(x) else None


def test_sweep_document_matches_the_file(capsys):
    assert run(capsys, "sweep", write("tiny.yaml", CONFIG), "-q", "-j", "1",
               "-o", "s.h5")[0] == 0
    doc = _show(capsys, "s.h5")
    with h5py.File("s.h5", "r") as f:
        g = f["sweep"]
        assert doc["provenance"] == {k: f.attrs[k] for k in (
            "securetrack_version", "created", "config_sha256", "physics_sha256")}
        assert doc["config"] == yaml.safe_load(f.attrs["config"])
        assert doc["scenario"] == "tiny" and doc["groups"] == ["sweep"]
        sw = doc["sweep"]
        assert sw["wait"] == g["wait"][()].tolist() and sw["alpha"] == g["alpha"][()].tolist()
        assert (sw["n_p"], sw["n_q"]) == (len(g["p"]), len(g["q"]))
        assert sw["points"] == g["J"].size
        assert sw["divergent"] == int(np.isinf(g["J"][()]).sum())
        assert len(sw["optima"]) == len(g["wait"]) * len(g["alpha"])  # every (D, alpha)
        for row in sw["optima"]:
            i = g["wait"][()].tolist().index(row["wait"])
            k = g["alpha"][()].tolist().index(row["alpha"])
            for name in ("p_star", "q_star", "J_star"):
                assert row[name] == _none_if_not_finite(g[name][i, k]), (row, name)
    assert "checked" not in doc


def test_no_optimum_is_null(capsys):
    """p = 0 only, GPS always jammed: every J is +inf, so no optimum: nulls, valid JSON."""
    cfg = write("none.yaml", "name: none\nwait: [0]\nalpha: [1.0]\n"
                             "grid: {p: [0.0], q: [0.5, 1.0]}\n")
    assert run(capsys, "sweep", cfg, "-q", "-j", "1", "-o", "n.h5")[0] == 0
    doc = _show(capsys, "n.h5")
    assert doc["sweep"]["optima"] == [{"wait": 0, "alpha": 1.0, "p_star": None,
                                       "q_star": None, "J_star": None}]
    assert doc["sweep"]["divergent"] == 2


def test_simulate_document_summarises_each_policy(capsys):
    cfg = write("tiny.yaml", CONFIG)
    assert run(capsys, "simulate", cfg, "--policy", "gps", "--policy", "p=0.4,q=0.6",
               "--alpha", "0.5", "-q", "-j", "1", "-o", "m.h5")[0] == 0
    doc = _show(capsys, "m.h5", "--check")
    sim = doc["simulate"]
    with h5py.File("m.h5", "r") as f:
        g = f["simulate"]
        for key in ("alpha", "wait", "runs", "steps", "seed", "sample_time"):
            assert sim[key] == g.attrs[key], key
        assert sim["plant"] == "linear"
        assert list(sim["policies"]) == ["gps", "p=0.4,q=0.6"]
        time = g["time"][()]
        for label, row in sim["policies"].items():
            pg = g[label]
            assert (row["p"], row["q"], row["J_bound"]) == tuple(
                float(pg.attrs[k]) for k in ("p", "q", "J_bound"))
            err = pg["error"][()]
            assert row["rms_error"] == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=1e-12)
            late = err[:, time >= 10.0 - 1e-9]
            assert row["rms_error_settled"] == pytest.approx(np.sqrt(np.mean(late ** 2)),
                                                             rel=1e-12)
            assert row["cost_mean"] == pytest.approx(pg["cost"][()].mean(), rel=1e-12)
            lo, hi = row["cost_ci95"]
            assert lo < row["cost_mean"] < hi
            assert row["diverged_runs"] == 0
        n = []
        f.visititems(lambda name, obj: n.append(name) if isinstance(obj, h5py.Dataset) else None)
    assert doc["checked"] == {"ok": True, "datasets": len(n)}


def test_short_runs_give_null_not_nan(capsys):
    cfg = write("short.yaml", CONFIG.replace("duration: 12.0", "duration: 2.0"))
    assert run(capsys, "simulate", cfg, "--policy", "gps", "-q", "-j", "1", "-o", "m.h5")[0] == 0
    doc = _show(capsys, "m.h5")  # _strict: no NaN token anywhere
    assert doc["simulate"]["policies"]["gps"]["rms_error_settled"] is None  # no t >= 10 s


def test_damaged_file_is_one_line_and_no_json(capsys):
    assert run(capsys, "sweep", write("tiny.yaml", CONFIG), "-q", "-j", "1",
               "-o", "s.h5")[0] == 0
    with h5py.File("s.h5", "r+") as f:
        f["sweep/p_star"][0, 0] = 0.5
    rc, out, err = run(capsys, "show", "s.h5", "--json")
    assert_one_line_error(rc, out, err, "/sweep/p_star", "checksum mismatch")
    assert out == ""
    rc, out, err = run(capsys, "show", "missing.h5", "--json")
    assert_one_line_error(rc, out, err, "missing.h5: no such file")
    assert out == ""


SPOOFED = ("name: tiny-spoof\nwait: [0]\nalpha: [0.2]\n" + GRID
           + "simulation:\n  runs: 6\n  duration: 20.0\n"
           + "  spoof: {sensor: gps, kind: ramp, states: [x], start: 8.0, rate: [1.0]}\n"
           + "  detector: {type: chi2, sensors: [gps], false_alarm: 0.01}\n")


def test_integrity_blocks_carry_what_show_prints(capsys):
    """show --json of a simulate file under a spoof carries the detection figures simulate
    printed, and of a detect file the detect table, both read back from the datasets."""
    cfg = write("spoof.yaml", SPOOFED)
    assert run(capsys, "simulate", cfg, "--policy", "gps", "-q", "-j", "1", "-o", "s.h5")[0] == 0
    assert run(capsys, "detect", cfg, "--policy", "gps", "-o", "d.h5")[0] == 0
    rc, text, _err = run(capsys, "show", "s.h5")
    assert rc == 0 and "false alarms" in text and "median max dev" in text
    det = _show(capsys, "s.h5")["simulate"]["detection"]["gps"]
    with h5py.File("s.h5", "r") as f:
        pg = f["simulate/gps"]
        t_det = pg["detection_time"][()]
        assert det["detected"] == pytest.approx(np.isfinite(t_det).mean(), rel=1e-12)
        assert det["median_detection_time"] == pytest.approx(
            np.median(t_det[np.isfinite(t_det)]), rel=1e-12)
        assert det["median_max_deviation"] == pytest.approx(
            np.median(pg["max_deviation"][()]), rel=1e-12)
        assert det["false_alarm_rate"] == pytest.approx(pg.attrs["false_alarm_rate"], rel=1e-12)
    doc = _show(capsys, "d.h5")["detect"]
    with h5py.File("d.h5", "r") as f:
        g = f["detect"]
        time, p_detect, dev = g["time"][()], g["p_detect"][()], g["deviation"][()]
        assert doc["arl0"] == pytest.approx(float(g["arl0"][()]), rel=1e-12)
    row = doc["policies"]["gps"]
    for m, p, d in zip(row["after_start"], row["p_detect"], row["deviation"]):
        k = int(np.argmin(np.abs(time - (8.0 + m))))     # the first step at start + m
        assert p == pytest.approx(p_detect[0, k], rel=1e-12)
        assert d == pytest.approx(dev[0, k], rel=1e-12)
