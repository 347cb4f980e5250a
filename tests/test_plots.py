"""Tests of securetrack_cli.plots: check what is drawn, not only that a figure exists."""
from __future__ import annotations

import io
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection, QuadMesh
from matplotlib.colors import LogNorm, to_rgba
from matplotlib.figure import Figure

from securetrack_cli.data.simulate import PolicyRun
from securetrack_cli.plots.simulate import (fig_cost_distribution, fig_covariance,
                                            fig_tracking_error, fig_trajectories,
                                            simulate_figures)
from securetrack_cli.plots.style import REGIME_COLORS_2, OPTIMAL_COLOR, policy_colors
from securetrack_cli.plots.sweep import (SWEEP_REGIME_NAMES, fig_cost_heatmap,
                                         fig_optimal_cost, fig_optimal_policy,
                                         fig_regime_map, sweep_figures)
from securetrack_cli.policy.regimes import sweep_regimes

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- fixtures
def _line(ax, label):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, f"expected one line labelled {label!r}, got {len(found)}"
    return found[0]


def _mesh(fig, gid):
    found = [c for ax in fig.axes for c in ax.collections
             if isinstance(c, QuadMesh) and c.get_gid() == gid]
    assert len(found) == 1
    return found[0]


def _legend_texts(fig):
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for lg in legends for t in lg.get_texts()]


@pytest.fixture
def sweep():
    """Small sweep, 2 wait times x 6 alphas x 5 p x 5 q, with known regimes.

    D=0: all-GPS, all-GPS, mixed, periodic, all-camera, all-camera
    D=1: all-GPS, all-GPS, all-GPS, mixed, all-camera, none
    """
    alpha = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    wait = np.array([0, 1])
    p = np.linspace(0, 1, 5)
    q = np.linspace(0, 1, 5)
    P, Q = np.meshgrid(p, q, indexing="ij")
    J = np.empty((2, 6, 5, 5))
    for d in range(2):
        for a in range(6):
            J[d, a] = 10.0 + d + 10 * alpha[a] * (1 - P) + 3 * P + (Q - 0.5) ** 2
            J[d, a][(P == 1.0) & (Q == 1.0)] = np.inf
            J[d, a][(P == 0.75) & (Q == 1.0)] = np.inf
            J[d, a, 0, 0] = np.nan
    p_star = np.array([[0, 0, 0.5, 1, 1, 1], [0, 0, 0, 0.25, 1, np.nan]])
    q_star = np.array([[1, 1, 0.5, 1, 0, 0], [1, 1, 1, 0.75, 0, np.nan]])
    j_star = np.array([[10, 12, 14, 14.5, 15, 15], [11, 13, 15, 16, 16, np.inf]], float)
    return dict(alpha=alpha, wait=wait, p=p, q=q, J=J, p_star=p_star, q_star=q_star,
                j_star=j_star, regime=sweep_regimes(p_star, q_star))


@pytest.fixture
def sim():
    rng = np.random.default_rng(1)
    steps, runs = 40, 7
    time = np.arange(steps + 1) * 0.1
    reference = np.c_[30 * np.cos(time), 30 * np.sin(time), np.full(steps + 1, 30.0)]
    policies = {}
    for k, label in enumerate(["gps", "optimal", "camera", "p=0.3,q=0.7"]):
        pos = reference[None] + rng.normal(0, 1 + k, (runs, steps + 1, 3))
        policies[label] = PolicyRun(
            position=pos,
            error=np.linalg.norm(pos - reference[None], axis=2),
            trace_cov=1 + k + rng.random((runs, steps + 1)),
            cost=10 * (1 + k) + rng.random(runs),
            J_bound=2.0 + k, p=0.1 * k, q=1 - 0.1 * k,
            sensor=np.ones((runs, steps), np.int8), attack=np.zeros((runs, steps), bool))
    return time, reference, policies


# --------------------------------------------------------------------------- colours
def test_policy_colors_optimal_blue_others_red_and_stable():
    a = policy_colors(["optimal", "gps", "camera", "periodic", "p=0.3,q=0.7"])
    assert a["optimal"] == OPTIMAL_COLOR
    r, g, b, _ = to_rgba(a["optimal"])
    assert b > r and b > g
    for label in ["gps", "camera", "periodic", "p=0.3,q=0.7"]:
        r, g, b, _ = to_rgba(a[label])
        assert r > g and r > b, f"{label} is not a red shade: {a[label]}"
    assert len(set(a.values())) == len(a), "colours must be distinct within a figure"
    # stable: the same label keeps its colour whatever the other labels are
    b2 = policy_colors(["p=0.3,q=0.7", "camera"])
    assert b2["p=0.3,q=0.7"] == a["p=0.3,q=0.7"] and b2["camera"] == a["camera"]
    assert list(b2) == ["p=0.3,q=0.7", "camera"]


# --------------------------------------------------------------------------- Fig. 2
def test_fig_optimal_policy_lines_and_right_axis(sweep):
    s = sweep
    fig = fig_optimal_policy(s["alpha"], s["p_star"][1], s["q_star"][1],
                                   s["j_star"][1], wait=1)
    assert isinstance(fig, Figure)
    left, right = fig.axes
    np.testing.assert_array_equal(_line(left, "p*").get_xdata(), s["alpha"])
    np.testing.assert_array_equal(_line(left, "p*").get_ydata(), s["p_star"][1])
    np.testing.assert_array_equal(_line(left, "q*").get_ydata(), s["q_star"][1])
    assert left.get_ylim()[0] <= 0 and left.get_ylim()[1] >= 1
    # J* lives on the twinx right-hand axis, not on the left one
    assert "J*" not in [ln.get_label() for ln in left.get_lines()]
    jy = np.asarray(_line(right, "J*").get_ydata(), float)
    np.testing.assert_array_equal(jy[:5], s["j_star"][1][:5])
    assert np.isnan(jy[5]), "+inf J* (no optimum) is a gap"
    assert right.get_shared_x_axes().joined(left, right)
    assert right.yaxis.get_label_position() == "right"
    assert "D = 1" in left.get_title()
    assert "[-]" in left.get_xlabel() and "[-]" in right.get_ylabel()
    assert "no optimum" in _legend_texts(fig)


def test_fig_optimal_policy_paper_scale(sweep):
    s = sweep
    fig = fig_optimal_policy(s["alpha"], s["p_star"][0], s["q_star"][0],
                                   s["j_star"][0], wait=0, paper_scale=True)
    assert len(fig.axes) == 1
    (ax,) = fig.axes
    np.testing.assert_allclose(_line(ax, "J*/20").get_ydata(), s["j_star"][0] / 20)
    assert "J*/20" in ax.get_ylabel()
    assert "J*/20" in _legend_texts(fig)


def test_fig_optimal_cost_one_line_per_wait(sweep):
    s = sweep
    fig = fig_optimal_cost(s["alpha"], s["wait"], s["j_star"])
    (ax,) = fig.axes
    for i, d in enumerate(s["wait"]):
        y = np.asarray(_line(ax, f"D = {d}").get_ydata(), float)
        expect = np.where(np.isfinite(s["j_star"][i]), s["j_star"][i], np.nan)
        np.testing.assert_array_equal(y, expect)


# --------------------------------------------------------------------------- regimes
def test_regime_codes_and_map_cells(sweep):
    s = sweep
    codes = s["regime"]  # the stored regime codes (policy.regimes)
    G, C, P, M, N = 1, 2, 7, 3, 0
    expect = np.array([[G, G, M, P, C, C], [G, G, G, M, C, N]])
    np.testing.assert_array_equal(codes, expect)
    names = SWEEP_REGIME_NAMES
    assert names[G].startswith("all-GPS") and names[C].startswith("all-camera")
    assert names[P].startswith("periodic") and names[M] == "mixed" and names[N] == "none"

    fig = fig_regime_map(s["alpha"], s["wait"], codes, names)
    mesh = _mesh(fig, "regime-mesh")
    cells = np.asarray(mesh.get_array()).reshape(2, 6)
    np.testing.assert_array_equal(cells, expect)
    # discrete colours: each code maps to its regime colour
    colours = {N: "#d9d9d9", G: "#e69f00", C: "#56b4e9", P: "#009e73", M: "#cc79a7"}
    assert colours == REGIME_COLORS_2
    rgba = mesh.cmap(mesh.norm(cells))
    for code, colour in colours.items():
        assert (cells == code).any()
        np.testing.assert_allclose(rgba[cells == code], [to_rgba(colour)] * (cells == code).sum())
    # an all-GPS row: every cell all-GPS
    row = sweep_regimes(np.zeros(4), np.ones(4))
    assert (row == G).all()
    # the legend: every class, in this order
    assert _legend_texts(fig) == ["none", "all-GPS (p*=0)", "all-camera (q*=0)",
                                  "periodic (p*=q*=1)", "mixed"]
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["0", "1"]


# --------------------------------------------------------------------------- heatmap
def test_fig_cost_heatmap_marker_inf_nan(sweep):
    s = sweep
    J = s["J"][0, 2]
    fig = fig_cost_heatmap(s["p"], s["q"], J, 0.4, 0, 0.5, 0.25)
    ax = fig.axes[0]
    opt = [ln for ln in ax.get_lines() if ln.get_label().startswith("optimum")]
    assert len(opt) == 1
    np.testing.assert_array_equal(opt[0].get_xdata(), [0.5])
    np.testing.assert_array_equal(opt[0].get_ydata(), [0.25])
    mesh = _mesh(fig, "cost-mesh")
    assert isinstance(mesh.norm, LogNorm)
    finite = np.isfinite(J)
    assert mesh.norm.vmin == J[finite].min() and mesh.norm.vmax == J[finite].max()
    arr = mesh.get_array()  # rows = q, columns = p
    assert arr.shape == (5, 5)
    over = np.array(mesh.cmap.get_over())
    normed = mesh.norm(arr)
    colours = mesh.cmap(normed)
    inf_cells = np.isposinf(J).T
    assert inf_cells.sum() == 2
    assert np.all(np.ma.getdata(normed)[inf_cells] > 1.0)
    np.testing.assert_allclose(colours[inf_cells], [over] * 2)
    # no finite cell gets the over colour
    assert not np.any(np.all(np.isclose(colours[finite.T], over), axis=1))
    # NaN (p = q = 0) is masked and blank (transparent 'bad' colour)
    assert np.ma.getmaskarray(arr)[0, 0] and np.ma.getmaskarray(arr).sum() == 1
    assert mesh.cmap.get_bad()[3] == 0
    np.testing.assert_allclose(np.ma.getdata(arr)[finite.T], J.T[finite.T])
    # said so in the colorbar label and the legend
    cbar_ax = fig.axes[1]
    assert "∞" in cbar_ax.get_ylabel()
    texts = _legend_texts(fig)
    assert any("∞" in t for t in texts) and any("p = q = 0" in t for t in texts)
    assert "α = 0.40" in ax.get_title() and "D = 0" in ax.get_title()


def test_fig_cost_heatmap_without_optimum(sweep):
    s = sweep
    J = np.full((5, 5), np.inf)
    J[0, 0] = np.nan
    fig = fig_cost_heatmap(s["p"], s["q"], J, 1.0, 1, np.nan, np.nan)
    ax = fig.axes[0]
    assert not [ln for ln in ax.get_lines() if ln.get_label().startswith("optimum")]
    assert "no optimum" in _legend_texts(fig)


# --------------------------------------------------------------------------- simulate
def test_fig_trajectories_data_and_colours(sim):
    time, reference, policies = sim
    positions = {k: v.position[0] for k, v in policies.items()}
    fig = fig_trajectories(time, reference, positions, 0.2, 3)
    ax3, ax2 = fig.axes
    assert ax3.name == "3d" and ax2.name == "rectilinear"
    colours = policy_colors(list(policies))
    for label, pos in positions.items():
        ln3 = _line(ax3, label)
        xs, ys, zs = ln3.get_data_3d()
        np.testing.assert_array_equal(np.c_[xs, ys, zs], pos)
        ln2 = _line(ax2, label)
        np.testing.assert_array_equal(ln2.get_xdata(), pos[:, 0])
        np.testing.assert_array_equal(ln2.get_ydata(), pos[:, 1])
        assert to_rgba(ln3.get_color()) == to_rgba(colours[label]) == to_rgba(ln2.get_color())
    ref = _line(ax3, "reference")
    assert ref.get_linestyle() == "--" and to_rgba(ref.get_color()) == to_rgba("black")
    np.testing.assert_array_equal(np.column_stack(ref.get_data_3d()), reference)
    assert to_rgba(_line(ax3, "optimal").get_color()) == to_rgba(OPTIMAL_COLOR)
    assert ax2.get_xlabel() == "x [m]" and ax2.get_ylabel() == "y [m]"
    assert ax3.get_zlabel() == "z [m]"
    assert "α = 0.20" in fig.get_suptitle() and "D = 3" in fig.get_suptitle()
    assert fig.get_size_inches()[0] == pytest.approx(7.0)


def test_fig_tracking_error_mean_and_band(sim):
    time, _, policies = sim
    errors = {k: v.error for k, v in policies.items()}
    fig = fig_tracking_error(time, errors)
    (ax,) = fig.axes
    for label, e in errors.items():
        ln = _line(ax, label)
        np.testing.assert_allclose(ln.get_xdata(), time)
        np.testing.assert_allclose(ln.get_ydata(), e.mean(axis=0))
        band = [c for c in ax.collections if c.get_gid() == f"band-{label}"]
        assert len(band) == 1 and isinstance(band[0], PolyCollection)
        verts = band[0].get_paths()[0].vertices
        lo, hi = np.percentile(e, [5, 95], axis=0)
        # the band's outline touches lo and hi at every time
        for k in (0, len(time) // 2, len(time) - 1):
            ys = verts[np.isclose(verts[:, 0], time[k]), 1]
            assert ys.min() == pytest.approx(lo[k]) and ys.max() == pytest.approx(hi[k])
        assert to_rgba(band[0].get_facecolor()[0], 1) == to_rgba(ln.get_color())
    assert ax.get_xlabel() == "time [s]" and "[m]" in ax.get_ylabel()


def test_fig_cost_distribution_boxes(sim):
    _, _, policies = sim
    costs = {k: v.cost for k, v in policies.items()}
    costs["camera"] = np.r_[costs["camera"], np.inf]
    fig = fig_cost_distribution(costs, alpha=0.2, wait=0)
    (ax,) = fig.axes
    colours = policy_colors(list(costs))
    order = ["optimal", "gps", "camera", "p=0.3,q=0.7"]
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    assert ticks[0] == "optimal" and ticks[2] == "camera\n(1 diverged)"
    boxes = [p for p in ax.patches if p.get_label() in order]
    assert [b.get_label() for b in boxes] == order
    for b in boxes:
        assert to_rgba(b.get_facecolor(), 1) == to_rgba(colours[b.get_label()])
    for k, label in enumerate(order, start=1):
        (med,) = [ln for ln in ax.get_lines() if ln.get_gid() == f"median-{label}"]
        c = np.asarray(costs[label])
        np.testing.assert_allclose(med.get_ydata(), np.median(c[np.isfinite(c)]))
        assert np.mean(med.get_xdata()) == pytest.approx(k)  # box k is policy k


def test_fig_covariance_mean_and_bound(sim):
    time, _, policies = sim
    tr = {k: v.trace_cov for k, v in policies.items()}
    jb = {k: v.J_bound for k, v in policies.items()}
    jb["camera"] = np.inf  # a divergent bound is not drawn
    fig = fig_covariance(time, tr, jb)
    (ax,) = fig.axes
    for label in tr:
        mean = _line(ax, label)
        np.testing.assert_allclose(mean.get_ydata(), tr[label].mean(axis=0))
        if label == "camera":
            assert "camera bound" not in [ln.get_label() for ln in ax.get_lines()]
            continue
        bound = _line(ax, f"{label} bound")
        assert bound.get_linestyle() not in ("-", "None")  # dashed
        np.testing.assert_allclose(bound.get_ydata(), [jb[label]] * 2)
        assert to_rgba(bound.get_color()) == to_rgba(mean.get_color())
        assert ax.get_ylim()[0] < jb[label] < ax.get_ylim()[1]
        # drawn over every mean line, with a halo: visible where a mean sits on it
        assert bound.get_zorder() > max(_line(ax, k).get_zorder() for k in tr)
        assert bound.get_path_effects()
    assert "Π" in ax.get_ylabel() or "Pi" in ax.get_ylabel()


def _pixels(fig, colour, tol=0.12):
    """Boolean (rows, cols) mask of rendered pixels close to ``colour`` (row 0 = top)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3] / 255.0
    return np.all(np.abs(img - np.asarray(to_rgba(colour)[:3])) < tol, axis=2)


def test_fig_covariance_every_line_shows_when_curves_coincide(sim):
    """optimal == gps (same p, q: identical runs) and a mean equal to its bound (camera):
    each colour must still reach the rendered image."""
    time, _, policies = sim
    tr = {k: v.trace_cov for k, v in policies.items()}
    tr["optimal"] = tr["gps"].copy()
    flat = np.full_like(tr["camera"], 7.5)
    tr["camera"] = flat
    jb = {k: v.J_bound for k, v in policies.items()}
    jb["optimal"] = jb["gps"]
    jb["camera"] = 7.5
    fig = fig_covariance(time, tr, jb)
    (ax,) = fig.axes
    opt, gps = _line(ax, "optimal"), _line(ax, "gps")
    assert opt.get_linewidth() > gps.get_linewidth()  # the first of equal means is wider
    b_opt, b_gps = _line(ax, "optimal bound"), _line(ax, "gps bound")
    assert b_opt.get_linestyle() != b_gps.get_linestyle() or \
        b_opt._dash_pattern != b_gps._dash_pattern  # alternating dashes
    assert any("(= optimal)" in t for t in _legend_texts(fig))
    colours = policy_colors(list(tr))
    for label in tr:
        assert _pixels(fig, colours[label]).sum() > 20, label


def test_heatmap_star_at_a_corner_is_drawn_whole():
    g = np.linspace(0.0, 1.0, 101)  # the paper's grid: a cell is far smaller than the star
    P, Q = np.meshgrid(g, g, indexing="ij")
    J = 10.0 + P + (1.0 - Q)
    J[0, 0] = np.nan
    fig = fig_cost_heatmap(g, g, J, 0.2, 0, 0.0, 1.0)
    ax = fig.axes[0]
    (opt,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("optimum")]
    assert not opt.get_clip_on()
    mask = _pixels(fig, "tab:red")
    x0, y0, x1, y1 = ax.get_window_extent().extents  # display pixels, origin bottom left
    h = mask.shape[0]
    top, left = int(round(h - y1)), int(round(x0))
    # red star pixels outside the axes, just beyond its top-left corner: the half that
    # a clipped marker loses (the colormap has no red; the legend star is far below)
    outside = mask[max(top - 12, 0):top, max(left - 12, 0):left + 12].sum() \
        + mask[top:top + 12, max(left - 12, 0):left].sum()
    assert outside > 3


def test_end_markers_are_not_clipped_and_data_stay_inside(sweep):
    s = sweep
    fig = fig_optimal_policy(s["alpha"], s["p_star"][0], s["q_star"][0],
                                   s["j_star"][0], 0)
    lines = [ln for a in fig.axes for ln in a.get_lines()]
    assert {ln.get_label() for ln in lines} >= {"p*", "q*", "J*"}
    for ln in lines:
        assert not ln.get_clip_on()
        a = ln.axes
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        ok = np.isfinite(y)
        lo, hi = sorted(a.get_ylim())
        assert np.all((x >= a.get_xlim()[0]) & (x <= a.get_xlim()[1]))
        assert np.all((y[ok] >= lo) & (y[ok] <= hi))  # so unclipped lines stay inside
    fig = fig_optimal_cost(s["alpha"], s["wait"], s["j_star"])
    assert all(not ln.get_clip_on() for ln in fig.axes[0].get_lines())


def test_coincident_policies_are_named_and_optimal_stays_visible(sim):
    time, reference, policies = sim
    policies["gps"] = policies["optimal"]  # p* = 0, q* = 1: the same runs
    figs = simulate_figures(time, reference, policies, 0.2, 0)
    for name in ("trajectories", "tracking-error", "covariance"):
        texts = _legend_texts(figs[name])
        assert "gps (= optimal)" in texts and "optimal" in texts, name
        assert not any("(=" in t for t in texts if not t.startswith("gps")), name
    ax = figs["tracking-error"].axes[0]
    assert _line(ax, "optimal").get_linewidth() > _line(ax, "gps").get_linewidth()
    colours = policy_colors(list(policies))
    for name in ("tracking-error", "covariance"):  # blue reaches the image
        assert _pixels(figs[name], colours["optimal"]).sum() > 20, name


def test_policy_colour_same_in_all_simulate_figures(sim):
    time, reference, policies = sim
    figs = simulate_figures(time, reference, policies, 0.85, 2)
    assert set(figs) == {"trajectories", "tracking-error", "cost", "covariance"}
    for label in policies:
        c_traj = _line(figs["trajectories"].axes[1], label).get_color()
        c_err = _line(figs["tracking-error"].axes[0], label).get_color()
        c_cov = _line(figs["covariance"].axes[0], label).get_color()
        box = [p for p in figs["cost"].axes[0].patches if p.get_label() == label][0]
        assert to_rgba(c_traj) == to_rgba(c_err) == to_rgba(c_cov) \
            == to_rgba(box.get_facecolor(), 1)
    # the trajectories figure shows the first run
    xs, ys, zs = _line(figs["trajectories"].axes[0], "gps").get_data_3d()
    np.testing.assert_array_equal(np.c_[xs, ys, zs], policies["gps"].position[0])
    for name, fig in figs.items():
        title = fig.get_suptitle() or fig.axes[0].get_title()
        assert "α = 0.85" in title and "D = 2" in title, name


# --------------------------------------------------------------------------- bundles
def test_sweep_figures_names_and_default_alphas(sweep):
    s = sweep
    figs = sweep_figures(**s)
    heat = sorted(k for k in figs if k.startswith("heatmap-"))
    assert {"fig2-D0", "fig2-D1", "optimal-cost", "regime-map"} <= set(figs)
    alphas0 = sorted(float(k.split("alpha")[1]) for k in heat if k.startswith("heatmap-D0-"))
    alphas1 = sorted(float(k.split("alpha")[1]) for k in heat if k.startswith("heatmap-D1-"))
    assert alphas0 == alphas1 and 3 <= len(alphas0) <= 4
    # chosen from the sweep's own values, inside the transition region 0.2 .. 0.8
    assert all(np.isclose(s["alpha"], a).any() for a in alphas0)
    assert min(alphas0) >= 0.2 and max(alphas0) <= 0.8
    assert "heatmap-D0-alpha0.40" in figs
    assert len(figs) == 2 + 2 + 2 * len(alphas0)
    # a heatmap is the J slice of its (D, alpha)
    mesh = _mesh(figs["heatmap-D1-alpha0.40"], "cost-mesh")
    J = s["J"][1, 2]
    np.testing.assert_allclose(np.ma.getdata(mesh.get_array())[np.isfinite(J).T],
                               J.T[np.isfinite(J).T])
    opt = [ln for ln in figs["heatmap-D1-alpha0.40"].axes[0].get_lines()
           if ln.get_label().startswith("optimum")][0]
    assert (opt.get_xdata()[0], opt.get_ydata()[0]) == (s["p_star"][1, 2], s["q_star"][1, 2])


def test_sweep_figures_requested_alphas_and_paper_scale(sweep):
    s = sweep
    figs = sweep_figures(**s, alphas=[0.6 + 1e-12], paper_scale=True)
    assert sorted(k for k in figs if k.startswith("heatmap")) == \
        ["heatmap-D0-alpha0.60", "heatmap-D1-alpha0.60"]
    assert len(figs["fig2-D0"].axes) == 1
    _line(figs["fig2-D0"].axes[0], "J*/20")


def test_sweep_figures_unknown_alpha_names_nearest(sweep):
    with pytest.raises(ValueError, match=r"nearest held value is 0\.6\b"):
        sweep_figures(**sweep, alphas=[0.55 + 1e-3])
    with pytest.raises(ValueError, match="0.2"):
        sweep_figures(**sweep, alphas=[0.2 + 1e-6])


def test_sweep_figures_shape_errors(sweep):
    bad = dict(sweep, J=sweep["J"][:, :, :, :4])
    with pytest.raises(ValueError, match="J has shape"):
        sweep_figures(**bad)


# --------------------------------------------------------------------------- output
def test_all_figures_save_png_pdf_svg(tmp_path, sweep, sim):
    time, reference, policies = sim
    figs = {**sweep_figures(**sweep),
            **simulate_figures(time, reference, policies, 0.2, 0)}
    for name, fig in figs.items():
        for ext in ("png", "pdf", "svg"):
            path = tmp_path / f"{name}.{ext}"
            fig.savefig(path)
            assert path.stat().st_size > 1000, path
        # lines stay vector: no artist is rasterised, the SVG embeds no raster image
        for ax in fig.axes:
            assert not any(ln.get_rasterized() for ln in ax.get_lines())
        if not name.startswith(("heatmap", "regime")):
            assert "<image" not in (tmp_path / f"{name}.svg").read_text()
    assert (tmp_path / "fig2-D0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "fig2-D0.pdf").read_bytes()[:5] == b"%PDF-"
    single = figs["fig2-D0"].get_size_inches()
    assert single[0] == pytest.approx(3.5)


def test_threads_build_figures_concurrently(sweep):
    s = sweep

    def build(d):
        fig = fig_optimal_policy(s["alpha"], s["p_star"][d], s["q_star"][d],
                                       s["j_star"][d], int(s["wait"][d]))
        fig.savefig(io.BytesIO(), format="png")  # render in the worker thread
        return _line(fig.axes[0], "p*").get_ydata()

    with ThreadPoolExecutor(4) as ex:
        out = list(ex.map(build, [0, 1, 0, 1]))
    np.testing.assert_array_equal(out[0], s["p_star"][0])
    np.testing.assert_array_equal(out[1], s["p_star"][1])


def test_no_pyplot_import():
    code = ("import sys, numpy as np; from securetrack_cli.plots import sweep as plots; "
            "f = plots.fig_optimal_cost(np.r_[0., 1.], [0], np.array([[1., 2.]])); "
            "import io; f.savefig(io.BytesIO(), format='pdf'); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


# --------------------------------------------------------------------------- read true
def test_a_constant_optimum_reads_its_value_without_an_offset():
    """J* = 0.0626 for every alpha, with the 1e-15 of rounding a sweep gives: the right
    axis reads 0.0626 (its ticks are the values, about it), no offset, no repeated tick."""
    from figurecheck import figure_faults

    alpha = np.linspace(0, 1, 21)
    j = 0.0626 + 1e-15 * np.sin(np.arange(21))
    fig = fig_optimal_policy(alpha, np.ones(21), np.zeros(21), j, 2)
    assert figure_faults(fig) == []
    right = fig.axes[1]
    lo, hi = right.get_ylim()
    assert lo < 0.0626 < hi and 0.05 < (hi - lo) / 0.0626 < 0.2
    ticks = [float(t.get_text().replace("−", "-")) for t in right.get_yticklabels()
             if t.get_text() and lo <= t.get_position()[1] <= hi]
    assert ticks and all(abs(t - 0.0626) < 0.01 for t in ticks)


def test_the_detector_figure_draws_the_threshold_alarms_and_switch_periods():
    from figurecheck import figure_faults
    from securetrack_cli.plots.integrity import fig_detector, switch_periods

    time = np.arange(300) * 0.1
    g = np.full(300, 1.0)
    g[200:] = 30.0
    g[150:160] = np.nan        # no tested sensor measured
    alarm = np.zeros(300, bool)
    alarm[[200, 205, 260]] = True
    # chi2 with 2 rows at 1 %: -2 ln 0.01 (the closed form of chi2.isf for 2 dof)
    tau = -2 * np.log(0.01)
    fig = fig_detector(time, g, alarm, {"threshold": tau}, "gnss", 1, 50,
                       spoof_start=12.0, hold=5.0)
    assert figure_faults(fig) == []
    ax = fig.axes[0]
    assert any(np.allclose(ln.get_ydata(), tau) for ln in ax.get_lines()
               if ln.get_label() == "threshold")
    marks = [ln for ln in ax.get_lines() if ln.get_label().startswith("alarms")]
    np.testing.assert_allclose(marks[0].get_xdata(), [20.0, 20.5, 26.0])
    assert switch_periods(time, alarm, 5.0) == [(20.0, 25.5), (26.0, 31.0)]
    assert any(ln.get_label() == "spoof starts (12 s)" for ln in ax.get_lines())
    assert "run 1 of 50" in ax.get_title()
