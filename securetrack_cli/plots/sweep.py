"""The figures of a sweep file: paper Fig. 2 per D, J*(α), the regime map, J(p, q) heatmaps
(:func:`sweep_figures`), and the burstiness comparison of several sweeps.

Sweep arrays: ``J`` is ``(n_D, n_alpha, n_p, n_q)`` (+inf where the bound of eq. (22)
diverges, NaN at p = q = 0); ``p_star``, ``q_star``, ``j_star`` are ``(n_D, n_alpha)``
with NaN/NaN/+inf where no optimum exists (eq. (24)); ``regime`` ``(n_D, n_alpha)`` holds
the regime code of each optimum (:mod:`securetrack_cli.policy.regimes`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from ..model.naming import PAPER_NAMES, Names
from .style import (fit_legend, COLUMN_WIDTH, FS_LABEL, FS_LEGEND, FS_TICK, FS_TITLE, as_vector,
                    cell_edges, check_ascending, finite_or_nan, format_alpha, new_figure,
                    regime_colors, style_axes, title_suffix)

__all__ = [
    "SWEEP_REGIME_NAMES",
    "fig_burstiness",
    "fig_cost_heatmap",
    "fig_optimal_cost",
    "fig_optimal_policy",
    "fig_regime_map",
    "sweep_figures",
]

#: Regime code of "no optimum" (securetrack_cli.policy.regimes.REGIME_NONE).
_REGIME_NONE = 0
#: Legend of the sweep's regime map, code -> text, in legend order.
SWEEP_REGIME_NAMES: Mapping[int, str] = {
    0: "none",
    1: "all-GPS (p*=0)",
    2: "all-camera (q*=0)",
    7: "periodic (p*=q*=1)",
    3: "mixed",
}
#: The optimal cost's axis label (its unit appended: Names.j_unit).
_J_STAR = r"$J^* = \mathrm{tr}\,\bar{\Pi}(p^*, q^*)$"


def sweep_regime_names(words: Names = PAPER_NAMES) -> dict[int, str]:
    """The regime map's legend in the scenario's sensor names (:data:`SWEEP_REGIME_NAMES`
    for the paper's)."""
    if words.paper:
        return dict(SWEEP_REGIME_NAMES)
    return {0: "none", 1: f"all-{words.s1} (p*=0)", 2: f"all-{words.s2} (q*=0)",
            7: "periodic (p*=q*=1)", 3: "mixed"}


# --------------------------------------------------------------------------- figures
def fig_optimal_policy(alpha, p_star, q_star, j_star, wait: int,
                       paper_scale: bool = False, words: Names = PAPER_NAMES) -> Figure:
    """Paper Fig. 2 for one wait time D: p*(α), q*(α) and the optimal cost J*(α).

    p* and q* are on the left axis ([0, 1]); J* is on a right-hand axis (twinx), or,
    with ``paper_scale=True``, J*/20 on the left axis as in the paper (line label
    ``'J*/20'``). Lines are labelled ``'p*'``, ``'q*'``, ``'J*'``/``'J*/20'``; +inf
    values of J* (no optimum) are gaps.
    """
    alpha = as_vector("alpha", alpha)
    n = alpha.size
    p_star = as_vector("p_star", p_star, n)
    q_star = as_vector("q_star", q_star, n)
    j_star = as_vector("j_star", j_star, n)
    j_plot = finite_or_nan(j_star)

    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    # clip_on=False: the markers at alpha = 0 and 1 (the x limits) are drawn whole; every
    # value lies inside the limits, so nothing else leaves the axes
    ax.plot(alpha, p_star, color="tab:blue", marker="o", markersize=2.5, linewidth=1.2,
            label="p*", clip_on=False)
    ax.plot(alpha, q_star, color="tab:orange", marker="s", markersize=2.5, linewidth=1.2,
            linestyle="--", label="q*", clip_on=False)
    handles = list(ax.get_lines())
    if paper_scale:
        (jl,) = ax.plot(alpha, j_plot / 20.0, color="tab:green", marker="^", markersize=2.5,
                        linewidth=1.2, linestyle="-.", label="J*/20", clip_on=False)
        handles.append(jl)
        top = max(1.05, float(np.nanmax(j_plot / 20.0)) * 1.05) if np.isfinite(j_plot).any() else 1.05
        ax.set_ylim(-0.05, top)
        style_axes(ax, "attack probability α [-]", "p*, q*, J*/20 [-]")
    else:
        ax.set_ylim(-0.05, 1.05)
        style_axes(ax, "attack probability α [-]", "p*, q* [-]")
        ax2 = ax.twinx()
        (jl,) = ax2.plot(alpha, j_plot, color="tab:green", marker="^", markersize=2.5,
                         linewidth=1.2, linestyle="-.", label="J*", clip_on=False)
        handles.append(jl)
        style_axes(ax2, None, words.with_unit(_J_STAR, words.j_unit()))
        ax2.yaxis.label.set_color("tab:green")
        ax2.tick_params(axis="y", colors="tab:green")
    ax.set_xlim(alpha.min() if n else 0, alpha.max() if n else 1)
    none = ~np.isfinite(j_star)
    if none.any():
        handles.append(Patch(facecolor="0.85", label="no optimum"))
        edges = cell_edges(alpha) if np.all(np.diff(alpha) > 0) else np.r_[alpha, alpha[-1]]
        for i in np.flatnonzero(none):
            ax.axvspan(edges[i], edges[i + 1], color="0.85", linewidth=0, zorder=0)
    fit_legend(fig, handles=handles, loc="outside lower center", ncols=len(handles),
               fontsize=FS_LEGEND, frameon=False)
    ax.set_title(f"Optimal policy, D = {int(wait)}", fontsize=FS_TITLE)
    return fig


def fig_optimal_cost(alpha, wait, j_star, words: Names = PAPER_NAMES) -> Figure:
    """Optimal cost J*(α) for every wait time D on one axes (paper Fig. 2, cost curves).

    One line per D, labelled ``'D = <d>'``; +inf (no optimum) values are gaps.
    """
    alpha = as_vector("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    j_star = np.asarray(j_star, dtype=float)
    if j_star.shape != (wait.size, alpha.size):
        raise ValueError(f"j_star has shape {j_star.shape}, expected {(wait.size, alpha.size)}")
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    markers = ("o", "s", "^", "D", "v", "P", "X")
    styles = ("-", "--", "-.", ":")
    cmap_colours = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9",
                    "#000000")
    for i, d in enumerate(wait):
        ax.plot(alpha, finite_or_nan(j_star[i]), color=cmap_colours[i % len(cmap_colours)],
                marker=markers[i % len(markers)], markersize=2.5, linewidth=1.2,
                linestyle=styles[i % len(styles)], label=f"D = {d}",
                clip_on=False)  # end markers at the x limits drawn whole
    style_axes(ax, "attack probability α [-]", words.with_unit(_J_STAR, words.j_unit()),
           "Optimal estimation cost")
    fit_legend(ax, fontsize=FS_LEGEND, title="wait time", title_fontsize=FS_LEGEND)
    if alpha.size:
        ax.set_xlim(alpha.min(), alpha.max())
    return fig


def fig_regime_map(alpha, wait, regime, names: Mapping[int, str]) -> Figure:
    """Categorical map of the optimal policy over (α, D), summarising paper Fig. 2.

    ``regime`` (n_D, n_alpha) holds the regime codes of :mod:`securetrack_cli.policy.regimes`
    (0 none, 1 all-GPS, 2 all-camera, 3 mixed, 7 periodic: ``sweep_regimes(p_star,
    q_star)``); cells are coloured by code and the mesh's array holds the codes, row by
    D, column by α; the D axis is categorical (one row per computed D). The legend
    lists the ``names`` (code -> text, e.g. :data:`SWEEP_REGIME_NAMES`) of the codes
    drawn, in its order.
    """
    alpha = as_vector("alpha", alpha)
    check_ascending("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    codes = np.asarray(regime).astype(int)
    if codes.shape != (wait.size, alpha.size):
        raise ValueError(f"regime has shape {codes.shape}, expected {(wait.size, alpha.size)}")
    classes = sorted(set(names) | set(np.unique(codes).tolist()))
    colors = regime_colors(classes, 2)

    fig = new_figure(COLUMN_WIDTH, 1.6 + 0.25 * wait.size)
    ax = fig.add_subplot()
    cmap = ListedColormap([colors[c] for c in classes])
    cuts = np.asarray(classes, dtype=float)  # one bin per code, split half-way between codes
    norm = BoundaryNorm(np.r_[cuts[0] - 0.5, 0.5 * (cuts[1:] + cuts[:-1]), cuts[-1] + 0.5],
                        cmap.N)
    rows = np.arange(wait.size)
    # alpha is a probability: the first and last cells end at 0 and 1, not beyond
    edges = np.clip(cell_edges(alpha), min(0.0, alpha[0]), max(1.0, alpha[-1]))
    mesh = ax.pcolormesh(edges, cell_edges(rows), codes, cmap=cmap, norm=norm,
                         edgecolors="face", linewidth=0)
    mesh.set_gid("regime-mesh")
    ax.set_yticks(rows, [str(d) for d in wait])
    for r in rows[1:]:  # one band per computed D, apart: no D lies between
        ax.axhline(r - 0.5, color="white", linewidth=2.5, gid="row-gap")
    style_axes(ax, "attack probability α [-]", "wait time D [steps]", "Optimal-policy regime")
    drawn = set(np.unique(codes).tolist())
    handles = [Patch(facecolor=colors[c], edgecolor="0.3", linewidth=0.5, label=name)
               for c, name in names.items() if c in drawn]
    fit_legend(fig, handles=handles, loc="outside lower center", ncols=3, fontsize=FS_LEGEND,
               frameon=False)
    return fig


def fig_cost_heatmap(p, q, J_slice, alpha: float, wait: int, p_star, q_star,
                     words: Names = PAPER_NAMES) -> Figure:
    """J(p, q) for one (D, α) on a log colour scale, with the optimum (p*, q*) marked.

    ``J_slice`` is ``(n_p, n_q)``. Cells where the bound diverges (+inf) get the
    colormap's 'over' colour (grey; shown on the colorbar's extension and in the
    legend); NaN cells (p = q = 0) are left blank. The optimum is the Line2D
    labelled ``'optimum ...'``.
    """
    p = as_vector("p", p)
    q = as_vector("q", q)
    check_ascending("p", p)
    check_ascending("q", q)
    J = np.asarray(J_slice, dtype=float)
    if J.shape != (p.size, q.size):
        raise ValueError(f"J_slice has shape {J.shape}, expected (n_p, n_q) = {(p.size, q.size)}")

    good = np.isfinite(J) & (J > 0)
    if good.any():
        vmin, vmax = float(J[good].min()), float(J[good].max())
    else:
        vmin, vmax = 1.0, 10.0
    if not vmax > vmin:
        vmin, vmax = vmin / np.sqrt(10.0), vmax * np.sqrt(10.0)
    over = "0.45"
    cmap = colormaps["viridis"].with_extremes(over=over, bad="none", under=over)
    # +inf -> a finite value above vmax, so the norm sends it to the 'over' colour
    # (LogNorm would otherwise mask it like NaN). NaN stays masked: blank.
    data = np.where(np.isposinf(J), vmax * 10.0, J)
    data = np.ma.masked_invalid(data).T  # rows = q, columns = p

    fig = new_figure(COLUMN_WIDTH, 3.4)
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(cell_edges(p), cell_edges(q), data, cmap=cmap,
                         norm=LogNorm(vmin=vmin, vmax=vmax), edgecolors="face", linewidth=0,
                         rasterized=p.size * q.size > 40000)
    mesh.set_gid("cost-mesh")
    cbar = fig.colorbar(mesh, ax=ax, extend="max", pad=0.02, shrink=0.9)
    cbar.set_label(words.with_unit("J(p, q)", words.j_unit()) + "   (grey ▲: +∞, diverges)",
                   fontsize=FS_LABEL)
    cbar.ax.tick_params(which="both", labelsize=FS_TICK)
    if vmax / vmin < 10.0:  # under a decade: plain numbers instead of 2×10^1 labels
        fmt = FuncFormatter(lambda v, _pos: f"{v:.3g}")
        cbar.ax.yaxis.set_major_formatter(fmt)
        cbar.ax.yaxis.set_minor_formatter(fmt)

    handles = [Patch(facecolor=over, label="J = +∞ (diverges)"),
               Patch(facecolor="white", edgecolor="0.3", linewidth=0.5,
                     label="undefined (p = q = 0)")]
    ps, qs = float(p_star), float(q_star)
    if np.isfinite(ps) and np.isfinite(qs):
        # the optimum is often a corner of the grid: drawn whole over the spines, not clipped
        (opt,) = ax.plot([ps], [qs], linestyle="none", marker="*", markersize=11,
                         markerfacecolor="tab:red", markeredgecolor="white",
                         markeredgewidth=0.8, clip_on=False, zorder=5,
                         label=f"optimum (p*, q*) = ({ps:.3g}, {qs:.3g})")
        handles.insert(0, opt)
    else:
        handles.insert(0, Line2D([], [], linestyle="none", marker="", label="no optimum"))
    ax.set_xlim(cell_edges(p)[0], cell_edges(p)[-1])
    ax.set_ylim(cell_edges(q)[0], cell_edges(q)[-1])
    ax.set_aspect("equal" if np.ptp(cell_edges(p)) == np.ptp(cell_edges(q)) else "auto")
    style_axes(ax, f"{words.p_label()} [-]", f"{words.q_label()} [-]",
           f"J(p, q){title_suffix(alpha, wait)}")
    fit_legend(fig, handles=handles, loc="outside lower center", ncols=2, fontsize=FS_LEGEND,
               frameon=False)
    return fig


# --------------------------------------------------------------------------- bundles
def _nearest_index(values: np.ndarray, a: float, tol: float = 1e-9) -> int:
    i = int(np.argmin(np.abs(values - a)))
    if abs(values[i] - a) > tol:
        raise ValueError(f"alpha = {a!r} is not in the sweep; nearest held value is "
                         f"{values[i]:.10g}")
    return i


def _default_alpha_indices(codes: np.ndarray, n_pick: int = 4) -> list[int]:
    """3-4 alpha indices spread over the transition region (where the regime changes)."""
    n = codes.shape[1]
    if n <= n_pick:
        return list(range(n))
    change: list[int] = []
    for row in codes:  # regime changes between consecutive α with an optimum
        valid = np.flatnonzero(row != _REGIME_NONE)
        step = np.flatnonzero(row[valid][1:] != row[valid][:-1])
        change.extend(valid[step].tolist() + valid[step + 1].tolist())
    if change:
        lo, hi = min(change), max(change)
    else:
        lo, hi = n // 4, (3 * n) // 4
    while hi - lo + 1 < 3:  # widen a too-narrow region symmetrically
        lo, hi = max(lo - 1, 0), min(hi + 1, n - 1)
    k = min(n_pick, hi - lo + 1)
    return sorted(set(int(round(x)) for x in np.linspace(lo, hi, k)))


def sweep_figures(alpha, wait, p, q, J, p_star, q_star, j_star, regime,
                  alphas: Sequence[float] | None = None,
                  paper_scale: bool = False,
                  names: Mapping[int, str] | None = None,
                  words: Names = PAPER_NAMES) -> dict[str, Figure]:
    """All figures of a sweep: paper Fig. 2 per D, J*(α), regime map, J(p, q) heatmaps.

    ``regime`` (n_D, n_alpha) is the regime code of each optimum
    (``securetrack_cli.policy.regimes.sweep_regimes(p_star, q_star)``), ``names`` the
    regime map's legend (:func:`fig_regime_map`; default :func:`sweep_regime_names` of
    ``words``), ``words`` the scenario's names (sensors, units).
    Keys: ``'fig2-D<d>'`` per wait time, ``'optimal-cost'``, ``'regime-map'``, and
    ``'heatmap-D<d>-alpha<a>'`` (``a`` with at least two decimals, e.g. ``0.40``) per
    wait time and per α in ``alphas``. ``alphas`` defaults to 3-4 of the sweep's own
    α values spread over the transition region (where the optimal regime changes
    for some D). A requested α not held by the sweep (tolerance 1e-9) raises
    :class:`ValueError` naming the nearest held value.
    """
    alpha = as_vector("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    p = as_vector("p", p)
    q = as_vector("q", q)
    J = np.asarray(J, dtype=float)
    shape = (wait.size, alpha.size, p.size, q.size)
    if J.shape != shape:
        raise ValueError(f"J has shape {J.shape}, expected (n_D, n_alpha, n_p, n_q) = {shape}")
    p_star = np.asarray(p_star, dtype=float)
    q_star = np.asarray(q_star, dtype=float)
    j_star = np.asarray(j_star, dtype=float)
    regime = np.asarray(regime).astype(int)
    for name, arr in (("p_star", p_star), ("q_star", q_star), ("j_star", j_star),
                      ("regime", regime)):
        if arr.shape != shape[:2]:
            raise ValueError(f"{name} has shape {arr.shape}, expected (n_D, n_alpha) = {shape[:2]}")

    if alphas is None:
        idx = _default_alpha_indices(regime)
    else:
        idx = [_nearest_index(alpha, float(a)) for a in alphas]

    names = sweep_regime_names(words) if names is None else names
    figs: dict[str, Figure] = {}
    for i, d in enumerate(wait):
        figs[f"fig2-D{d}"] = fig_optimal_policy(alpha, p_star[i], q_star[i], j_star[i], int(d),
                                                paper_scale=paper_scale, words=words)
    figs["optimal-cost"] = fig_optimal_cost(alpha, wait, j_star, words)
    figs["regime-map"] = fig_regime_map(alpha, wait, regime, names)
    for i, d in enumerate(wait):
        for k in idx:
            figs[f"heatmap-D{d}-alpha{format_alpha(alpha[k])}"] = fig_cost_heatmap(
                p, q, J[i, k], float(alpha[k]), int(d), p_star[i, k], q_star[i, k], words)
    return figs


def fig_burstiness(alpha, wait, results: Mapping[float, Mapping[str, np.ndarray]]) -> Figure:
    """What burstiness does at the same average jam rate (Section VI).

    ``results`` maps the jammer's correlation c to that sweep's ``J_star``, ``p_star``,
    ``q_star`` (each (n_D, n_alpha)) on common ``alpha`` and ``wait`` axes. Top row: J*(α)
    per D, one line per c; bottom row: the optimal policy's share of time on the camera,
    (D+1) p* / (q* + (D+1) p*).
    """
    alpha = as_vector("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    colours = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00")
    styles = ("-", "--", "-.", ":", (0, (1, 1)))
    fig = new_figure(max(COLUMN_WIDTH, 2.4 * wait.size), 4.4)
    axes = fig.subplots(2, wait.size, squeeze=False, sharex=True)
    for col, d in enumerate(wait):
        for i, (c, res) in enumerate(sorted(results.items())):
            j_star = np.asarray(res["J_star"], dtype=float)
            p_star = np.asarray(res["p_star"], dtype=float)
            q_star = np.asarray(res["q_star"], dtype=float)
            if j_star.shape != (wait.size, alpha.size):
                raise ValueError(f"c = {c}: J_star has shape {j_star.shape}, expected "
                                 f"{(wait.size, alpha.size)}")
            style = dict(color=colours[i % len(colours)], linestyle=styles[i % len(styles)],
                         linewidth=1.3, label=f"c = {c:g}")
            axes[0, col].plot(alpha, finite_or_nan(j_star[col]), **style)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = (d + 1) * p_star[col] / (q_star[col] + (d + 1) * p_star[col])
            axes[1, col].plot(alpha, share, drawstyle="steps-mid", **style)
        style_axes(axes[0, col], None, r"$J^*$ [-]" if col == 0 else None, f"D = {d}")
        style_axes(axes[1, col], "average jam rate α [-]",
               "camera share of time [-]" if col == 0 else None)
        axes[1, col].set_ylim(-0.04, 1.04)
        axes[1, col].set_xlim(alpha.min(), alpha.max())
    fit_legend(axes[0, 0], fontsize=FS_LEGEND, title="burst memory", title_fontsize=FS_LEGEND)
    return fig

