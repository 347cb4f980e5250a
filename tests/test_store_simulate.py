"""write_simulate / read_simulate: the /simulate layout, checksums, clear errors."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from securetrack_cli.store import common as store
from securetrack_cli.store.simulate import (POLICY_DATASETS, SimulateData, read_simulate,
                                            write_simulate)
from securetrack_cli.scenario.load import default_scenario
from securetrack_cli.errors import UserError

RUNS, STEPS = 3, 8
LABELS = ("optimal", "gps", "p=0.3,q=0.7")


def _prov():
    s = default_scenario()
    return store.Provenance(s.to_yaml(), s.config_sha256(), s.physics_sha256())


def _sim(runs=RUNS, steps=STEPS, seed=1):
    rng = np.random.default_rng(seed)
    time = np.arange(steps + 1) * 0.1
    ang = 2 * np.pi * time / time[-1]
    reference = np.stack([np.cos(ang), np.sin(ang), np.full_like(ang, 2.0)], axis=1)
    policies = {}
    for k, label in enumerate(LABELS):
        pos = reference[None] + 0.05 * (k + 1) * rng.standard_normal((runs, steps + 1, 3))
        err = np.linalg.norm(pos - reference[None], axis=2)
        policies[label] = dict(
            p=0.1 * (k + 1), q=1.0 - 0.1 * k, J_bound=[1.5, np.inf, 2.5][k],
            position=pos, error=err, trace_cov=1.0 + rng.random((runs, steps + 1)),
            sensor=rng.integers(1, 3, (runs, steps)).astype(np.int8),
            attack=rng.random((runs, steps)) < 0.3, cost=err.mean(axis=1))
    attrs = dict(alpha=0.2, wait=0, runs=runs, steps=steps, seed=seed, plant="linear",
                 sample_time=0.1)
    return time, reference, attrs, policies


def _write(path, *sim):
    sim = sim or _sim()
    with store.atomic_h5(path, _prov()) as f:
        write_simulate(f, *sim)
    return sim


def test_round_trip(tmp_path):
    path = tmp_path / "sim.h5"
    time, reference, attrs, policies = _write(path)
    s = read_simulate(path)
    assert isinstance(s, SimulateData)
    assert (s.alpha, s.wait, s.runs, s.steps, s.seed, s.plant, s.sample_time) == (
        0.2, 0, RUNS, STEPS, 1, "linear", 0.1)
    np.testing.assert_array_equal(s.time, time)
    np.testing.assert_array_equal(s.reference, reference)
    assert list(s.policies) == list(LABELS)  # written order kept
    for label, pol in policies.items():
        got = s.policies[label]
        assert set(got) == set(pol)
        for key in ("p", "q", "J_bound"):
            assert got[key] == pol[key]
        for name in POLICY_DATASETS:
            np.testing.assert_array_equal(got[name], pol[name])
        assert got["sensor"].dtype == np.int8
        assert got["attack"].dtype == np.bool_
    assert s.info.groups == ("simulate",)
    # every dataset carries a checksum, and the big ones are chunked + compressed
    # time, reference and the run, step, axis dimension scales, then the policies' arrays
    assert len(store.verify_file(path)) == 5 + len(LABELS) * len(POLICY_DATASETS)
    with h5py.File(path) as f:
        ds = f["simulate/optimal/position"]
        assert ds.compression == "gzip" and ds.fletcher32 and ds.chunks[1:] == (STEPS + 1, 3)


def test_checksum_mismatch_detected(tmp_path):
    path = tmp_path / "sim.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f["simulate/gps/cost"][0] += 1.0  # data changed, sha256 attribute not
    with pytest.raises(UserError, match=r"/simulate/gps/cost: checksum mismatch"):
        read_simulate(path)


def test_missing_group(tmp_path):
    path = tmp_path / "sweep-only.h5"
    with store.atomic_h5(path, _prov()) as f:
        f.create_group("sweep")
    with pytest.raises(UserError, match=r"not a simulate file \(no /simulate group\)"):
        read_simulate(path)


def test_not_securetrack(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = 1
    with pytest.raises(UserError, match="not a securetrack file"):
        read_simulate(path)
    with pytest.raises(UserError, match="no such file"):
        read_simulate(tmp_path / "missing.h5")


def test_incomplete_policy(tmp_path):
    path = tmp_path / "sim.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        del f["simulate/optimal/trace_cov"]
    with pytest.raises(UserError, match=r"/simulate/optimal is incomplete \(missing trace_cov\)"):
        read_simulate(path)


def test_shape_mismatch_on_read(tmp_path):
    path = tmp_path / "sim.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f["simulate"].attrs["runs"] = RUNS + 1
    with pytest.raises(UserError, match=r"/simulate/\S+/position has shape"):
        read_simulate(path)


def test_writer_rejects_bad_input(tmp_path):
    time, reference, attrs, policies = _sim()
    bad = {k: v for k, v in attrs.items() if k != "seed"}
    with pytest.raises(ValueError, match="attrs missing seed"):
        _write(tmp_path / "a.h5", time, reference, bad, policies)
    pol = dict(policies, gps=dict(policies["gps"], cost=np.zeros(RUNS + 1)))
    with pytest.raises(ValueError, match=r"gps/cost has shape"):
        _write(tmp_path / "b.h5", time, reference, attrs, pol)
    pol = dict(policies, gps={k: v for k, v in policies["gps"].items() if k != "attack"})
    with pytest.raises(ValueError, match=r"missing \['attack'\]"):
        _write(tmp_path / "c.h5", time, reference, attrs, pol)
    with pytest.raises(ValueError, match="cannot be a policy group name"):
        _write(tmp_path / "d.h5", time, reference, attrs, {"a/b": policies["gps"]})
    assert not list(tmp_path.iterdir())  # atomic_h5 leaves nothing behind


def test_show_summarises_simulate(tmp_path, capsys):
    from clikit import run

    path = tmp_path / "sim.h5"
    _write(path)
    rc, out, err = run(capsys, "show", path, "--check")
    assert rc == 0, err
    # the summary table simulate prints (one row per policy), not the raw attributes
    assert "  alpha = 0.2, D = " in out and "mean tr P (steady)" in out
    rows = [line.split()[0] for line in out.splitlines() if line.startswith("  ")
            and line.split()[0] in LABELS]
    assert rows == list(LABELS) and "[[" not in out
    assert f"checksums  ok ({5 + len(LABELS) * 6} datasets)" in out  # 3 dimension scales
