"""Result files read by xarray through h5netcdf (the netCDF-4 view of HDF5 dimension
scales): named dimensions and coordinates for /sweep and /simulate, equal to what the
plain h5py readers return; the scales are checksummed like every dataset."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

from securetrack_cli.data.simulate import PolicyRun, SimulateData  # noqa: E402
from securetrack_cli.store import common as store  # noqa: E402
from securetrack_cli.store import simulate as simulate_layout  # noqa: E402
from securetrack_cli.store.files import read_simulate, read_sweep  # noqa: E402

from clikit import GRID, assert_one_line_error, run, write  # noqa: E402

CONFIG = ("name: tiny\nwait: [0, 2]\nalpha: [0.2, 0.6, 0.8]\n" + GRID
          + "simulation: {runs: 5, duration: 2.0}\n")


pytestmark = pytest.mark.usefixtures("isolated")


@pytest.fixture
def files(capsys):
    cfg = write("tiny.yaml", CONFIG)
    rc, _, err = run(capsys, "sweep", cfg, "-q", "-j", "1", "-o", "sweep.h5")
    assert rc == 0, err
    rc, _, err = run(capsys, "simulate", cfg, "--policy", "gps", "--policy", "camera",
                     "--alpha", "0.6", "--wait", "2", "-q", "-j", "1", "-o", "sim.h5")
    assert rc == 0, err
    return "sweep.h5", "sim.h5"


def test_sweep_group_has_named_dimensions_and_coordinates(files):
    s = read_sweep(files[0])
    with xr.open_dataset(files[0], group="sweep", engine="h5netcdf") as ds:
        assert ds["J"].dims == ("wait", "alpha", "p", "q")
        assert ds["p_star"].dims == ds["J_star"].dims == ("wait", "alpha")
        for name in ("wait", "alpha", "p", "q"):
            assert np.array_equal(ds[name].values, getattr(s, name))
        assert np.array_equal(ds["J"].values, s.J, equal_nan=True)
        # label-based selection gives the right slice
        sel = ds["J"].sel(wait=2, alpha=0.6).values
        assert np.array_equal(sel, s.J[1, 1], equal_nan=True)


def test_simulate_groups_have_named_dimensions(files):
    sim = read_simulate(files[1])
    runs, steps = sim.runs, sim.steps
    with xr.open_dataset(files[1], group="simulate/camera", engine="h5netcdf") as ds:
        assert not [d for d in ds.dims if str(d).startswith("phony_dim")]
        assert dict(ds.sizes) == {"run": runs, "time": steps + 1, "axis": 3, "step": steps}
        want = {"position": ("run", "time", "axis"), "error": ("run", "time"),
                "trace_cov": ("run", "time"), "sensor": ("run", "step"),
                "attack": ("run", "step"), "cost": ("run",)}
        assert {k: ds[k].dims for k in want} == want
        for k in want:
            assert np.array_equal(ds[k].values, getattr(sim.policies["camera"], k),
                                  equal_nan=True), k
        assert ds.attrs["p"] == 1.0 and ds.attrs["q"] == 0.0
    with xr.open_dataset(files[1], group="simulate", engine="h5netcdf") as top:
        assert top["reference"].dims == ("time", "axis")
        assert np.array_equal(top["time"].values, sim.time)
        assert list(top["axis"].values) == ["x", "y", "z"]
        assert np.array_equal(top["run"].values, np.arange(runs))
        assert np.array_equal(top["step"].values, np.arange(steps))
        assert top.attrs["alpha"] == 0.6 and top.attrs["wait"] == 2


def test_datatree_gives_policy_groups_their_coordinates(files):
    sim = read_simulate(files[1])
    tree = xr.open_datatree(files[1], engine="h5netcdf")
    try:
        gps = tree["simulate/gps"]
        z = gps["position"].sel(axis="z", run=3)
        assert np.array_equal(z.values, sim.policies["gps"].position[3, :, 2])
        assert np.array_equal(z["time"].values, sim.time)
        late = gps["error"].sel(time=slice(1.0, None))
        assert late.sizes["time"] == int(np.sum(sim.time >= 1.0 - 1e-9))
    finally:
        tree.close()


def test_scales_are_checksummed_and_files_stay_plain_hdf5(files, capsys):
    names = store.verify_file(files[1])
    assert {"/simulate/run", "/simulate/step", "/simulate/axis", "/simulate/time"} <= set(names)
    with h5py.File(files[1], "r") as f:  # plain h5py: the scale is an ordinary dataset
        assert f["simulate/axis"][()].tolist() == [b"x", b"y", b"z"]
        assert f["simulate/gps/position"].dims[0][0].name == "/simulate/run"
    rc, out, _ = run(capsys, "show", files[1], "--check")
    assert rc == 0 and "checksums  ok" in out
    with h5py.File(files[1], "r+") as f:  # damage a scale's data: caught like any dataset
        f["simulate/run"][0] = 7
    rc, out, err = run(capsys, "show", files[1], "--check")
    assert_one_line_error(rc, out, err, "/simulate/run", "checksum mismatch")


@pytest.mark.parametrize("label", ["run", "step", "axis", "time", "reference"])
def test_scale_names_cannot_be_policy_labels(tmp_path, label):
    steps, runs = 2, 1
    pol = PolicyRun(p=0.0, q=1.0, J_bound=1.0, position=np.zeros((runs, steps + 1, 3)),
                    error=np.zeros((runs, steps + 1)), trace_cov=np.zeros((runs, steps + 1)),
                    sensor=np.ones((runs, steps), np.int8),
                    attack=np.zeros((runs, steps), bool), cost=np.zeros(runs))
    data = SimulateData(info=None, alpha=0.1, wait=0, runs=runs, steps=steps, seed=0,
                        plant="linear", sample_time=0.1, time=np.arange(steps + 1) * 0.1,
                        reference=np.zeros((steps + 1, 3)), policies={label: pol})
    with h5py.File(tmp_path / "x.h5", "w") as f, pytest.raises(ValueError, match="policy group"):
        simulate_layout.write(f, data)


def test_the_readme_xarray_example_runs(capsys):
    from test_api import README, readme_block

    if not README.exists():
        pytest.skip("README.md not beside the tests")
    quick = CONFIG.replace("name: tiny", "name: quick").replace("alpha: [0.2, 0.6, 0.8]",
                                                                 "alpha: [0.0, 0.5, 1.0]")
    quick = quick.replace("wait: [0, 2]", "wait: [0, 1]").replace("duration: 2.0",
                                                                  "duration: 12.0")
    cfg = write("quick.yaml", quick)
    assert run(capsys, "sweep", cfg, "-q", "-j", "1")[0] == 0
    assert run(capsys, "simulate", cfg, "-q", "-j", "1")[0] == 0  # results/quick-simulate.h5
    code = readme_block("Result files (HDF5)")
    exec(compile(code, "README.md:Result files", "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out.splitlines()
    assert out[1] == "('run', 'time', 'axis')"
    s = read_sweep("results/quick.h5")
    assert float(out[0]) == pytest.approx(np.nanmin(s.J[1, 1]))
