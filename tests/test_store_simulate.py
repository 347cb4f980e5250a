"""The /simulate layout: written and read back, checksums, clear errors."""
from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from securetrack_cli.data.provenance import result_info
from securetrack_cli.data.simulate import PolicyRun, SimulateData
from securetrack_cli.errors import UserError
from securetrack_cli.scenario.load import default_scenario
from securetrack_cli.store import common as store
from securetrack_cli.store.files import read_simulate, save
from securetrack_cli.store.simulate import POLICY_DATASETS

RUNS, STEPS = 3, 8
LABELS = ("optimal", "gps", "p=0.3,q=0.7")


def _prov():
    return result_info(default_scenario(), "simulate")


def _sim(runs=RUNS, steps=STEPS, seed=1) -> SimulateData:
    rng = np.random.default_rng(seed)
    time = np.arange(steps + 1) * 0.1
    ang = 2 * np.pi * time / time[-1]
    reference = np.stack([np.cos(ang), np.sin(ang), np.full_like(ang, 2.0)], axis=1)
    policies = {}
    for k, label in enumerate(LABELS):
        pos = reference[None] + 0.05 * (k + 1) * rng.standard_normal((runs, steps + 1, 3))
        err = np.linalg.norm(pos - reference[None], axis=2)
        policies[label] = PolicyRun(
            p=0.1 * (k + 1), q=1.0 - 0.1 * k, J_bound=[1.5, np.inf, 2.5][k],
            position=pos, error=err, trace_cov=1.0 + rng.random((runs, steps + 1)),
            sensor=rng.integers(1, 3, (runs, steps)).astype(np.int8),
            attack=rng.random((runs, steps)) < 0.3, cost=err.mean(axis=1))
    return SimulateData(_prov(), alpha=0.2, wait=0, runs=runs, steps=steps, seed=seed,
                        plant="linear", sample_time=0.1, time=time, reference=reference,
                        policies=policies)


def _write(path, sim=None):
    sim = sim or _sim()
    save(sim, path)
    return sim


def test_round_trip(tmp_path):
    path = tmp_path / "sim.h5"
    sim = _write(path)
    s = read_simulate(path)
    assert isinstance(s, SimulateData)
    assert (s.alpha, s.wait, s.runs, s.steps, s.seed, s.plant, s.sample_time) == (
        0.2, 0, RUNS, STEPS, 1, "linear", 0.1)
    np.testing.assert_array_equal(s.time, sim.time)
    np.testing.assert_array_equal(s.reference, sim.reference)
    assert list(s.policies) == list(LABELS)  # written order kept
    for label, pol in sim.policies.items():
        got = s.policies[label]
        for key in ("p", "q", "J_bound"):
            assert getattr(got, key) == getattr(pol, key)
        for name in POLICY_DATASETS:
            np.testing.assert_array_equal(getattr(got, name), getattr(pol, name))
        assert got.sensor.dtype == np.int8
        assert got.attack.dtype == np.bool_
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
    sim = _sim()
    with pytest.raises(ValueError, match=r"time \(10,\)"):
        _write(tmp_path / "a.h5", dataclasses.replace(sim, time=np.zeros(STEPS + 2)))
    gps = dataclasses.replace(sim.policies["gps"], cost=np.zeros(RUNS + 1))
    with pytest.raises(ValueError, match=r"gps/cost has shape"):
        _write(tmp_path / "b.h5", dataclasses.replace(sim, policies={**sim.policies,
                                                                     "gps": gps}))
    gps = dataclasses.replace(sim.policies["gps"], attack=np.zeros((RUNS, STEPS - 1), bool))
    with pytest.raises(ValueError, match=r"gps/attack has shape"):
        _write(tmp_path / "c.h5", dataclasses.replace(sim, policies={**sim.policies,
                                                                     "gps": gps}))
    with pytest.raises(ValueError, match="cannot be a policy group name"):
        _write(tmp_path / "d.h5", dataclasses.replace(sim, policies={"a/b": gps}))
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
