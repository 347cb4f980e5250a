"""The figures of an optimize file: the refined Fig. 2 per D (continuous p*(α), q*(α) with
the exact regime boundaries), the regime map from those boundaries and, for three or more
sensors, each sensor's share of time (:func:`optimize_figures`); and the robust defence's
J(α) of fixed policies next to J*(α) (:func:`robust_figures`, from a stored robust result);
the price in J of a stealthy-reach limit (:func:`reach_limit_figures`).

Regimes are the codes of :mod:`securetrack_cli.policy.regimes`, coloured as in
:mod:`securetrack_cli.plots.style`.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..model.naming import PAPER_NAMES, Names
from .style import (fit_legend, COLUMN_WIDTH, DOUBLE_WIDTH, FS_LEGEND, FS_TICK, SENSOR_COLORS,
                    as_vector, cell_edges, check_ascending, finite_or_nan, new_figure,
                    regime_colors, style_axes)

__all__ = [
    "fig_optimize_policy",
    "fig_optimize_regime_map",
    "fig_robust",
    "fig_sensor_usage",
    "optimize_figures",
    "reach_limit_figures",
    "regime_segments",
    "robust_figures",
]


# --------------------------------------------------------------------------- figures
def _draw_policy(ax, alpha, p_star, q_star, j_plot, boundaries, ga, p_grid, q_grid,
                 markers: bool):
    ax.plot(alpha, p_star, color="tab:blue", linewidth=1.3, label="p*")
    ax.plot(alpha, q_star, color="tab:orange", linewidth=1.3, linestyle="--", label="q*")
    if markers:
        ax.plot(ga, p_grid, linestyle="none", marker="o", markersize=3,
                markerfacecolor="none", color="tab:blue", label="p* grid")
        ax.plot(ga, q_grid, linestyle="none", marker="s", markersize=3,
                markerfacecolor="none", color="tab:orange", label="q* grid")
    for bnd in boundaries:
        ax.axvline(bnd, color="0.4", linestyle=":", linewidth=0.8, zorder=0)
    ax.set_ylim(-0.05, 1.05)
    ax2 = ax.twinx()
    (jl,) = ax2.plot(alpha, j_plot, color="tab:green", linewidth=1.2, linestyle="-.",
                     label="J*")
    ax2.tick_params(axis="y", colors="tab:green", labelsize=FS_TICK)
    return [h for h in ax.get_lines() if not h.get_label().startswith("_")] + [jl], ax2


def fig_optimize_policy(alpha, p_star, q_star, j_star, wait: int, boundaries=(),
                        p_grid=None, q_grid=None, grid_alpha=None,
                        words: Names = PAPER_NAMES) -> Figure:
    """The refined Fig. 2 for one D: continuous p*(α), q*(α) (lines), J*(α) on a right
    axis, the regime boundaries as dotted vertical lines and, when given, the grid
    optimum (p_grid, q_grid) as markers at ``grid_alpha`` (default ``alpha``). ``alpha``
    need not be the axis: :func:`optimize_figures` adds both ends of every boundary
    bracket, so a jump is drawn at its exact place. With boundaries, a second panel
    zooms on them (from 0.01 below the first to 0.01 above the last). Lines are labelled
    ``'p*'``, ``'q*'``, ``'J*'``; markers ``'p* grid'``, ``'q* grid'``; +inf values of
    J* are gaps."""
    alpha = as_vector("alpha", alpha)
    n = alpha.size
    p_star = as_vector("p_star", p_star, n)
    q_star = as_vector("q_star", q_star, n)
    j_plot = finite_or_nan(as_vector("j_star", j_star, n))
    bnds = np.asarray(boundaries, dtype=float).ravel()
    markers = p_grid is not None and q_grid is not None
    ga = alpha if grid_alpha is None else as_vector("grid_alpha", grid_alpha)
    pg = as_vector("p_grid", p_grid, ga.size) if markers else None
    qg = as_vector("q_grid", q_grid, ga.size) if markers else None
    zoom = bnds.size > 0 and n > 0
    fig = new_figure(DOUBLE_WIDTH if zoom else COLUMN_WIDTH, 2.8)
    axes = fig.subplots(1, 2) if zoom else [fig.add_subplot()]
    handles, ax2 = _draw_policy(axes[0], alpha, p_star, q_star, j_plot, bnds, ga, pg, qg,
                                markers)
    style_axes(axes[0], "attack probability α [-]", "p*, q* [-]",
           f"Optimal policy (refined), D = {int(wait)}")
    if n:
        axes[0].set_xlim(alpha.min(), alpha.max())
    if zoom:
        lo, hi = max(bnds.min() - 0.01, alpha.min()), min(bnds.max() + 0.01, alpha.max())
        _h, ax2z = _draw_policy(axes[1], alpha, p_star, q_star, j_plot, bnds, ga, pg, qg,
                                markers)
        axes[1].set_xlim(lo, hi)
        inside = (alpha >= lo) & (alpha <= hi) & np.isfinite(j_plot)
        if inside.any():
            jlo, jhi = np.min(j_plot[inside]), np.max(j_plot[inside])
            pad = 0.05 * (jhi - jlo) or 0.05 * abs(jhi) or 1.0
            ax2z.set_ylim(jlo - pad, jhi + pad)
        style_axes(axes[1], "attack probability α [-]", None, "transition (zoom)")
        style_axes(ax2z, None, words.with_unit(r"$J^*$", words.j_unit()))
        ax2z.yaxis.label.set_color("tab:green")
        style_axes(ax2, None, words.with_unit(r"$J^*$", words.j_unit()))
        ax2.yaxis.label.set_color("tab:green")
        handles.append(Line2D([], [], color="0.4", linestyle=":", linewidth=0.8,
                              label="boundary"))
    else:
        style_axes(ax2, None, words.with_unit(r"$J^* = \mathrm{tr}\,\bar{\Pi}(p^*, q^*)$",
                                          words.j_unit()))
        ax2.yaxis.label.set_color("tab:green")
    fit_legend(fig, handles=handles, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=FS_LEGEND, frameon=False)
    return fig


def regime_segments(alpha, regime_row, boundary_alpha=(), boundary_above=()) -> list[tuple[float, float, int]]:
    """The regime of one D along α as segments [(start, end, code)]: from the first α
    (its regime) to the first boundary, then each boundary's regime above it up to the
    next. Without boundaries, segments follow the α axis (cell edges half-way)."""
    alpha = as_vector("alpha", alpha)
    row = np.asarray(regime_row).astype(int).ravel()
    ba = np.asarray(boundary_alpha, dtype=float).ravel()
    bc = np.asarray(boundary_above).astype(int).ravel()
    order = np.argsort(ba, kind="stable")
    ba, bc = ba[order], bc[order]
    if not alpha.size:
        return []
    edges = cell_edges(alpha) if alpha.size > 1 else np.array([alpha[0] - 0.005, alpha[0] + 0.005])
    # alpha is a probability: the first and last cells end at 0 and 1, not beyond
    lo = float(min(alpha[0], max(edges[0], 0.0)))
    hi = float(max(alpha[-1], min(edges[-1], 1.0)))
    if not ba.size:  # cells between consecutive changes along the α axis
        segs, start = [], lo
        for k in range(1, row.size):
            if row[k] != row[k - 1]:
                segs.append((start, float(edges[k]), int(row[k - 1])))
                start = float(edges[k])
        segs.append((start, hi, int(row[-1])))
        return segs
    segs, start, code = [], lo, int(row[0])
    for a, c in zip(ba, bc):
        segs.append((start, float(a), code))
        start, code = float(a), int(c)
    segs.append((start, hi, code))
    return segs


def fig_optimize_regime_map(alpha, wait, regime, names: Mapping[int, str], n_sensors: int,
                            boundary_wait=(), boundary_alpha=(), boundary_above=()) -> Figure:
    """Regime of the refined optimum over (α, D): per D a band of :func:`regime_segments`
    (the exact boundaries where they were located, each drawn as a black line; patches
    carry gid ``'regime-<code>'``)."""
    from matplotlib.patches import Rectangle

    alpha = as_vector("alpha", alpha)
    check_ascending("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    regime = np.asarray(regime).astype(int)
    if regime.shape != (wait.size, alpha.size):
        raise ValueError(f"regime has shape {regime.shape}, expected {(wait.size, alpha.size)}")
    bw = np.asarray(boundary_wait).astype(int).ravel()
    ba = np.asarray(boundary_alpha, dtype=float).ravel()
    bc = np.asarray(boundary_above).astype(int).ravel()
    if not (bw.size == ba.size == bc.size):
        raise ValueError("boundary_wait, boundary_alpha, boundary_above differ in length")
    rows_segs = [regime_segments(alpha, regime[i], ba[bw == d], bc[bw == d])
                 for i, d in enumerate(wait)]
    present = sorted({c for segs in rows_segs for _, _, c in segs})
    colors = regime_colors(present, n_sensors)
    fig = new_figure(COLUMN_WIDTH, 1.7 + 0.25 * wait.size)
    ax = fig.add_subplot()
    for r, segs in enumerate(rows_segs):
        for start, end, c in segs:
            ax.add_patch(Rectangle((start, r - 0.5), end - start, 1.0, facecolor=colors[c],
                                   edgecolor="none", gid=f"regime-{c}"))
        for a in ba[bw == wait[r]]:
            ax.plot([a, a], [r - 0.5, r + 0.5], color="black", linewidth=0.8, gid="boundary")
    if rows_segs and rows_segs[0]:
        ax.set_xlim(min(s[0][0] for s in rows_segs), max(s[-1][1] for s in rows_segs))
    ax.set_ylim(-0.5, wait.size - 0.5)
    ax.set_yticks(np.arange(wait.size), [str(d) for d in wait])
    for r in range(1, wait.size):  # one band per computed D, apart: no D lies between
        ax.axhline(r - 0.5, color="white", linewidth=2.5, gid="row-gap")
    style_axes(ax, "attack probability α [-]", "wait time D [steps]",
           "Optimal-policy regime (refined)")
    handles = [Patch(facecolor=colors[c], edgecolor="0.3", linewidth=0.5,
                     label=str(names.get(c, c))) for c in present]
    if ba.size:
        handles.append(Line2D([], [], color="black", linewidth=0.8, label="exact boundary"))
    fit_legend(fig, handles=handles, loc="outside lower center", ncols=2, fontsize=FS_LEGEND,
               frameon=False)
    return fig


def fig_sensor_usage(alpha, usage, wait: int, boundaries=(),
                     sensors: tuple[str, ...] = ()) -> Figure:
    """Stationary share of time on each sensor (its waits included) under the optimal
    policy against α, one line per sensor (labelled with its name in ``sensors``, else
    ``'S1'``, ``'S2'``, ...), boundaries dotted."""
    alpha = as_vector("alpha", alpha)
    usage = np.asarray(usage, dtype=float)
    if usage.ndim != 2 or usage.shape[0] != alpha.size:
        raise ValueError(f"usage has shape {usage.shape}, expected ({alpha.size}, N)")
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    for s in range(usage.shape[1]):
        ax.plot(alpha, usage[:, s], color=SENSOR_COLORS[s % len(SENSOR_COLORS)],
                linewidth=1.3, linestyle=("-", "--", "-.", ":")[s % 4],
                label=sensors[s] if s < len(sensors) else f"S{s + 1}")
    for b in np.asarray(boundaries, dtype=float).ravel():
        ax.axvline(b, color="0.4", linestyle=":", linewidth=0.8, zorder=0)
    ax.set_ylim(-0.05, 1.05)
    if alpha.size:
        ax.set_xlim(alpha.min(), alpha.max())
    style_axes(ax, "attack probability α [-]", "share of time [-]",
           f"Sensor usage of the optimal policy, D = {int(wait)}")
    fit_legend(ax, fontsize=FS_LEGEND, ncols=min(usage.shape[1], 4))
    return fig


def optimize_figures(alpha, wait, policy, J_star, usage, regime, x_grid,
                     names: Mapping[int, str], boundary_wait=(), boundary_alpha=(),
                     boundary_above=(), grid_markers: bool = False,
                     boundary_brackets=None, boundary_points=None,
                     samples: Mapping[str, np.ndarray] | None = None,
                     words: Names = PAPER_NAMES) -> dict[str, Figure]:
    """All figures of an optimize file.

    Keys: ``'optimize-fig2-D<d>'`` per D (N = 2: the refined Fig. 2; grid optimum as
    markers when ``grid_markers``), ``'optimize-regime-map'``, and for N >= 3
    ``'optimize-usage-D<d>'`` per D. ``policy`` (n_D, n_alpha, N, N), ``J_star``
    (n_D, n_alpha), ``usage`` (n_D, n_alpha, N), ``regime`` (n_D, n_alpha), ``x_grid``
    (n_D, n_alpha, d). ``boundary_brackets`` (n_b, 2): (alpha_lo, alpha_hi) of each
    boundary, ``boundary_points``: (x_below (n_b, d), x_above, J_below (n_b,), J_above),
    the optima at both ends, and ``samples`` (``wait``, ``alpha``, ``J_star``, ``x``: the
    optima the bisection computed between axis points) are drawn into the policy lines.
    """
    alpha = as_vector("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    policy = np.asarray(policy, dtype=float)
    if policy.ndim != 4 or policy.shape[:2] != (wait.size, alpha.size):
        raise ValueError(f"policy has shape {policy.shape}, expected (n_D, n_alpha, N, N)")
    n = policy.shape[-1]
    bw = np.asarray(boundary_wait).astype(int).ravel()
    ba = np.asarray(boundary_alpha, dtype=float).ravel()
    figs: dict[str, Figure] = {}
    x_grid = np.asarray(x_grid, dtype=float)
    for i, d in enumerate(wait):
        mine = ba[bw == d]
        if n == 2:
            pg = x_grid[i, :, 0] if grid_markers else None
            qg = x_grid[i, :, 1] if grid_markers else None
            a_, p_, q_, j_ = (alpha, policy[i, :, 0, 1], policy[i, :, 1, 0],
                              np.asarray(J_star, float)[i])
            if boundary_points is not None:  # both ends of each bracket: exact jumps
                sel = bw == d
                xb, xa, jb, ja = (np.asarray(v) for v in boundary_points)
                lo_hi = np.asarray(boundary_brackets, float)
                a_ = np.concatenate([a_, lo_hi[sel, 0], lo_hi[sel, 1]])
                p_ = np.concatenate([p_, xb[sel, 0], xa[sel, 0]])
                q_ = np.concatenate([q_, xb[sel, 1], xa[sel, 1]])
                j_ = np.concatenate([j_, jb[sel], ja[sel]])
            if samples is not None and len(samples.get("alpha", ())):
                sel = np.asarray(samples["wait"]).astype(int) == d
                xs = np.asarray(samples["x"], float)
                a_ = np.concatenate([a_, np.asarray(samples["alpha"], float)[sel]])
                p_ = np.concatenate([p_, xs[sel, 0]])
                q_ = np.concatenate([q_, xs[sel, 1]])
                j_ = np.concatenate([j_, np.asarray(samples["J_star"], float)[sel]])
            order = np.argsort(a_, kind="stable")
            a_, p_, q_, j_ = a_[order], p_[order], q_[order], j_[order]
            figs[f"optimize-fig2-D{d}"] = fig_optimize_policy(
                a_, p_, q_, j_, int(d), mine, pg, qg, grid_alpha=alpha, words=words)
        else:
            figs[f"optimize-usage-D{d}"] = fig_sensor_usage(
                alpha, usage[i], int(d), mine, () if words.paper else words.sensors)
    figs["optimize-regime-map"] = fig_optimize_regime_map(alpha, wait, regime, names, n, bw, ba,
                                                          boundary_above)
    return figs

# --------------------------------------------------------------------------- robust defence
def fig_robust(alpha, j_star, curves: Mapping[str, np.ndarray], low: float, high: float,
               wait: int, words: Names = PAPER_NAMES) -> Figure:
    """J(alpha) of fixed policies (e.g. ``'minimax regret'``, ``'worst case'``) next to
    J*(alpha) over [low, high] (shaded). ``alpha`` (n,), ``j_star`` (n,), each curve (n,);
    the J* line has gid ``'J_star'``, each curve's line is labelled with its key."""
    alpha = as_vector("alpha", alpha)
    j_star = as_vector("j_star", j_star, alpha.size)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    ax.axvspan(low, high, color="0.9", linewidth=0, zorder=0)
    line, = ax.plot(alpha, finite_or_nan(j_star), color="black", linewidth=1.4,
                    label="J*(α) (α known)")
    line.set_gid("J_star")
    shades = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
    for i, (label, jj) in enumerate(curves.items()):
        ax.plot(alpha, finite_or_nan(as_vector(label, jj, alpha.size)), color=shades[i % 4],
                linestyle=("--", ":", "-.", "-")[i % 4], linewidth=1.2, label=label)
    style_axes(ax, "attack probability α [-]",
           words.with_unit(r"bound $J = \mathrm{tr}\,\bar{\Pi}$", words.j_unit()),
           f"Robust policies for α in [{low:g}, {high:g}], D = {int(wait)}")
    ax.set_xlim(alpha[0], alpha[-1])
    fit_legend(fig, handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=FS_LEGEND, frameon=False)
    return fig


def robust_figures(data, words: Names = PAPER_NAMES) -> dict:
    """``plot``'s figures of /optimize/robust: ``robust-D<d>`` (J(alpha) of both policies
    next to J*(alpha)), from the stored curves (none if the file has no curves)."""
    figs = {}
    if data.curves is None:
        return figs
    for i, d in enumerate(np.asarray(data.wait)):
        c = {k: np.asarray(v[i], float) for k, v in data.curves.items()}
        ok = np.isfinite(c["alpha"])
        figs[f"robust-D{int(d)}"] = fig_robust(
            c["alpha"][ok], c["J_star"][ok],
            {f"minimax regret ({data.p[i]:.3g}, {data.q[i]:.3g})": c["J_robust"][ok],
             f"worst case ({data.worst_p[i]:.3g}, {data.worst_q[i]:.3g})": c["J_worst_case"][ok]},
            data.low, data.high, int(d), words)
    return figs


# --------------------------------------------------------------------------- reach limit
def reach_limit_figures(data, words: Names = PAPER_NAMES) -> dict:
    """``plot``'s figure of /optimize/reach_limited: ``reach-limit``, per D J*(alpha)
    (thin) and the J of the least-J policy within the reach limit (thick; an open marker
    where no policy is within it, the least reach's J)."""
    rl = data.reach_limited
    alpha = as_vector("alpha", data.alpha)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    shades = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")
    for i, d in enumerate(np.asarray(data.wait)):
        c = shades[i % len(shades)]
        ax.plot(alpha, finite_or_nan(data.J_star[i]), color=c, linewidth=0.9, linestyle=":",
                marker=".", label=f"J* (D = {int(d)})")
        line, = ax.plot(alpha, finite_or_nan(rl.J[i]), color=c, linewidth=1.6, marker="o",
                        markersize=3, label=f"reach <= {rl.limit:g} m (D = {int(d)})")
        line.set_gid(f"reach_limited-D{int(d)}")
        over = rl.reach[i] > rl.limit
        if over.any():
            ax.plot(alpha[over], rl.J[i][over], linestyle="none", marker="o", markersize=6,
                    markerfacecolor="none", markeredgecolor=c)
    style_axes(ax, "attack probability α [-]",
               words.with_unit(r"bound $J = \mathrm{tr}\,\bar{\Pi}$", words.j_unit()),
               f"Least J with stealthy reach at most {rl.limit:g} m (level {rl.level:g})")
    fit_legend(fig, handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=FS_LEGEND, frameon=False)
    return {"reach-limit": fig}
