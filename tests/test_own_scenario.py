"""A scenario of the user's own (configs/fixed-wing.yaml: states north .. v_climb, sensors
gps, vo_camera and an always-on baro) reads in its own words: every command's printed
text and every figure's words (titles, axis labels, legend and tick texts) name its
sensors and states, and none of the paper's quadrotor words (UAV, x [m], camera, GPS,
J_bound, ...) appears. The paper's scenario keeps its words (tests/test_plots.py and the
figures of docs/figures).

The commands are the every-scenario table's flight of the fixed-wing (tests/scenariokit.py:
alpha = 0.2 and 0.3, D = 0, p and q in steps of 0.25, three 12-second Monte Carlo runs
flying every policy, `vo_camera` and `camera` both), so the whole chain takes seconds; the
regime maps of two computed D (0 and 2) are drawn from synthetic data in
tests/test_names.py.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from scenariokit import run_cli

#: the fixed-wing's flight is shared with tests/test_every_scenario.py: one worker flies it
pytestmark = pytest.mark.xdist_group("flights")

ROOT = Path(__file__).resolve().parents[1]

#: Words of the paper's quadrotor that must not appear for the fixed-wing (whole words:
#: `vo_camera` is its own sensor, `camera` alone is the paper's).
FORBIDDEN = [r"\bUAV\b", r"\bquadrotor\b", r"(?<![\w])camera(?![\w])", r"GPS",
             r"\b[xyz] \[m\]", r"top view \(x-y\)", r"J_bound", r"tr\(Pi\) ss", r"J_est",
             r"S1 → S2", r"S2 → S1", r"\[-\]   \(grey"]


def _forbidden(text: str) -> list[str]:
    return [p for p in FORBIDDEN if re.search(p, text)]


def _strings(value) -> list[str]:
    """The string values (not the keys) of a JSON document."""
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings(v)]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return [value] if isinstance(value, str) else []


def _words(fig) -> list[str]:
    """Every text a reader sees on a figure: the title, each axes' title, axis labels
    (z too) and tick labels, every legend's texts."""
    out = [fig._suptitle.get_text()] if fig._suptitle is not None else []
    for leg in fig.legends:
        out += [t.get_text() for t in leg.get_texts()]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            out.append(ax.get_zlabel())
        out += [t.get_text() for t in ax.get_xticklabels() + ax.get_yticklabels()]
        if ax.get_legend() is not None:
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [w for w in out if w]


@pytest.fixture(scope="module")
def fixed_wing(flights):
    """Every command on the fixed-wing (the every-scenario table's flight of it, and
    validate): (printed text per command, figures by name)."""
    flight = flights("fixed-wing")
    printed = {"validate": run_cli("validate", flight.config)}
    printed.update(flight.commands)
    for file, (text, doc) in flight.shown.items():
        printed[f"show {file}"], printed[f"show --json {file}"] = text, doc
    for name, ran in printed.items():
        assert ran.rc == 0, f"{name}: {ran.err}"
    return {name: ran.out for name, ran in printed.items()}, flight.figures


def test_printed_text_speaks_the_scenarios_words(fixed_wing):
    printed, _ = fixed_wing
    for name, text in printed.items():
        if name.startswith("show --json"):  # field names are for scripts (docs/files.md):
            doc = json.loads(text)          # its words are the values (not the config's)
            text = " | ".join(_strings({k: v for k, v in doc.items() if k != "config"}))
        assert not _forbidden(text), f"{name}: {_forbidden(text)}\n{text}"
    table = printed["simulate"]
    labels = [line.split()[0] for line in table.splitlines()[2:] if line.strip()
              and not line.startswith("wrote")]
    # the sensors' own names label S1 / S2 alone; `camera` is accepted as S2 and named so
    assert labels[:4] == ["optimal", "gps", "vo_camera", "vo_camera"] or \
        {"gps", "vo_camera"} <= set(labels), table
    assert "mean tr P (steady)" in table and "bound" in table and "RMS [m]" in table
    # show prints the table simulate printed when it wrote the file (not raw attributes)
    rows = [line for line in table.splitlines() if line.startswith(("optimal ", "gps "))]
    shown = printed["show simulate.h5"]
    assert all(row in shown for row in rows) and "[[" not in shown
    assert "all-gps (p* = 0)" in printed["optimize --robust"]
    # optimize prints the robust table that show prints of its file
    robust = [line for line in printed["optimize --robust"].splitlines() if "alpha in [" in line]
    assert robust and robust[0] in printed["show optimize_robust.h5"]
    # show --json carries the blocks the text shows: the robust policies too
    doc = json.loads(printed["show --json optimize_robust.h5"])
    assert [r["wait"] for r in doc["robust"]["policies"]] == [0]
    assert doc["robust"]["low"] == 0.2 and doc["robust"]["high"] == 0.3
    sim = json.loads(printed["show --json simulate.h5"])
    assert set(sim["simulate"]["policies"]) >= {"gps", "vo_camera"} and "adaptive" in sim


def test_figures_speak_the_scenarios_words(fixed_wing):
    _, figures = fixed_wing
    assert {"trajectories", "tracking-error", "covariance", "regime-map",
            "optimize-regime-map", "robust-D0", "adaptive-policy"} <= set(figures), \
        sorted(figures)
    for name, fig in figures.items():
        words = " | ".join(_words(fig))
        assert not _forbidden(words), f"{name}: {_forbidden(words)}: {words}"
    traj = figures["trajectories"]
    ax3, ax2 = traj.axes[:2]
    assert (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()) == \
        ("north [m]", "east [m]", "alt [m]")
    assert ax2.get_title() == "top view (north-east)"
    heat = next(f for n, f in figures.items() if n.startswith("heatmap"))
    assert heat.axes[0].get_xlabel() == "p (gps → vo_camera) [-]"
    # J adds the error variances of metres and metres per second: its unit says so
    cov = figures["covariance"].axes[0].get_ylabel()
    assert cov.endswith("[m² + (m/s)²]"), cov
    pol = figures["adaptive-policy"]
    assert "p (gps → vo_camera)" in _words(pol)
    # every axis is labelled (a twin axis carries J*)
    for name in ("fig2-D0", "optimize-fig2-D0"):
        for ax in figures[name].axes:
            assert ax.get_xlabel() or ax.get_ylabel(), name


def test_regime_maps_show_only_what_is_computed(fixed_wing):
    """The D axis is categorical (one row per computed D), and the legends list only the
    regimes drawn."""
    _, figures = fixed_wing
    for name in ("regime-map", "optimize-regime-map"):
        fig = figures[name]
        ax = fig.axes[0]
        assert [t.get_text() for t in ax.get_yticklabels()] == ["0"], name
        assert ax.get_ylim()[1] - ax.get_ylim()[0] == pytest.approx(1.0), name
        legend = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
        if name == "regime-map":
            (mesh,) = [c for c in ax.collections if c.get_gid() == "regime-mesh"]
            drawn = np.unique(np.asarray(mesh.get_array()))
        else:
            drawn = {p.get_gid() for p in ax.patches}
        regimes = [t for t in legend if t != "exact boundary"]
        assert len(regimes) == len(drawn), (name, legend, drawn)


def test_tracking_error_is_drawn_from_the_settling_time(fixed_wing):
    _, figures = fixed_wing
    ax = figures["tracking-error"].axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert np.min(lines["optimal"].get_xdata()) == pytest.approx(10.0)
    faint = [ln for ln in ax.get_lines() if str(ln.get_gid()).startswith("start-")]
    assert faint and all(ln.get_alpha() < 1 for ln in faint)
    assert max(np.max(ln.get_xdata()) for ln in faint) == pytest.approx(10.0)


def test_the_files_speak_the_scenarios_words_and_the_umask(flights):
    """The HDF5 long names name the fixed-wing's sensors, the position coordinate its
    reference states (xarray selects north by name), and every result file and figure has
    the mode the umask gives a new file."""
    import os

    import h5py

    flight = flights("fixed-wing")
    with h5py.File(flight.directory / "sweep.h5", "r") as f:
        assert f["sweep/p"].attrs["long_name"] == "P(gps -> vo_camera) p"
        assert f["sweep/q"].attrs["long_name"] == "P(vo_camera -> gps) q"
        assert f["sweep/wait"].attrs["long_name"] == "vo_camera wait D [steps]"
    with h5py.File(flight.directory / "simulate.h5", "r") as f:
        assert [a.decode() for a in f["simulate/axis"][()]] == ["north", "east", "alt"]
        assert f["simulate/reference"].attrs["units"] == "m"
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    tree = xr.open_datatree(flight.directory / "simulate.h5", engine="h5netcdf")
    north = tree["simulate/gps"].position.sel(axis="north")
    np.testing.assert_array_equal(north.values, tree["simulate/gps"].position.values[..., 0])
    mask = os.umask(0)
    os.umask(mask)
    files = [flight.directory / name for name in flight.written()]
    files += sorted((flight.directory / "plots").rglob("*.png"))
    assert files and {oct(p.stat().st_mode & 0o777) for p in files} == {oct(0o666 & ~mask)}


def test_the_robust_worst_case_follows_the_documented_tie_rule():
    """On q = 0 the bound does not depend on p (the chain stays on S2): a grid's rounding
    noise must not choose among them; the README's rule takes the largest p + q, (1, 0),
    the sweep's optimum at HIGH."""
    from types import SimpleNamespace

    from securetrack_cli.workflows.defences import robust_from_sweep

    p = q = np.linspace(0.0, 1.0, 6)
    alpha = np.array([0.1, 0.9])
    J = np.full((1, 2, 6, 6), 5.0)
    J[0, :, :, 1:] = 4.0 + np.linspace(0, 1, 5)  # q > 0 costs more at HIGH
    J[0, 1, 1:, 0] = 2.0 * (1.0 + 1e-13 * np.array([3, 1, 4, 1, 5]))  # q = 0: flat, noisy
    J[0, 0, 1:, 0] = 1.5 * (1.0 + 1e-13 * np.array([2, 7, 1, 8, 2]))
    J[0, :, 0, 0] = np.nan
    J_star = np.nanmin(J[0].reshape(2, -1), axis=1)[None]
    sweep = SimpleNamespace(alpha=alpha, p=p, q=q, J=J, J_star=J_star, wait=np.array([2]),
                            info=SimpleNamespace(path="s.h5"))
    _robust, (wp, wq, wj) = robust_from_sweep(sweep, 0, 0.1, 0.9)
    assert (wp, wq) == (1.0, 0.0) and wj == pytest.approx(2.0)
