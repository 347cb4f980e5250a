"""Figures of the paper (Figs. 2-4) and of the project's sweep/simulate outputs.

Pure drawing: every function takes numpy arrays and returns a
:class:`matplotlib.figure.Figure` built directly (no ``pyplot``, no global figure
state, no file I/O), so it runs headless and from several threads at once. Save
with ``fig.savefig(path)``; lines are never rasterised, so PDF/SVG are exact.

Conventions
-----------
* Sweep arrays: ``J`` is ``(n_D, n_alpha, n_p, n_q)`` (+inf where the bound of
  eq. (22) diverges, NaN at p = q = 0); ``p_star``, ``q_star``, ``j_star`` are
  ``(n_D, n_alpha)`` with NaN/NaN/+inf where no optimum exists.
* Policy colours (:func:`policy_colors`): ``'optimal'`` is blue, every other
  policy a shade of red, as in the paper's Figs. 3-4; a label always gets the
  same colour, in every figure.
"""
from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

import mpl_toolkits.mplot3d  # noqa: F401  (registers the '3d' projection)

__all__ = [
    "OPTIMAL_COLOR",
    "REGIMES",
    "fig_cost_distribution",
    "fig_cost_heatmap",
    "fig_covariance",
    "fig_optimal_cost",
    "fig_optimal_policy",
    "fig_optimize_policy",
    "fig_optimize_regime_map",
    "fig_sensor_usage",
    "optimize_figures",
    "regime_segments",
    "fig_regime_map",
    "fig_tracking_error",
    "fig_trajectories",
    "policy_colors",
    "regime_codes",
    "simulate_figures",
    "sweep_figures",
]

# --------------------------------------------------------------------------- sizes
#: Width of one journal column and of a two-column (two-panel) figure, inches.
COLUMN_WIDTH = 3.5
DOUBLE_WIDTH = 7.0
_FS_LABEL = 9
_FS_TICK = 8
_FS_LEGEND = 7
_FS_TITLE = 9

# --------------------------------------------------------------------------- colours
#: The optimal policy is blue in the paper's Figs. 3-4.
OPTIMAL_COLOR = "#1f77b4"
#: Fixed red shades for the policies the project names itself.
_KNOWN_POLICY_COLORS = {
    "gps": "#d62728",       # red
    "camera": "#8b0000",    # dark red
    "periodic": "#f08080",  # light coral
}
#: Further red shades for any other label (e.g. 'p=0.3,q=0.7'), picked by a hash
#: of the label so the choice does not depend on which other policies are drawn.
_RED_SHADES = ("#e6550d", "#c51b7d", "#7f2704", "#fb6a4a", "#f4a582", "#a50026")
_REFERENCE_STYLE = dict(color="black", linestyle="--", linewidth=1.0, label="reference")


def policy_colors(labels: Sequence[str]) -> dict[str, str]:
    """Colour (hex string) of each policy label, as in the paper's Figs. 3-4.

    ``'optimal'`` is always blue; ``'gps'``, ``'camera'``, ``'periodic'`` have fixed
    red shades; any other label gets a red shade chosen from a hash (CRC-32) of the
    label, so the same label has the same colour in every figure. Only if two such
    labels collide within one call is the later one (in sorted order) moved to the
    next free shade.
    """
    out: dict[str, str] = {}
    used: set[str] = set()
    for label in labels:
        if label == "optimal":
            out[label] = OPTIMAL_COLOR
        elif label in _KNOWN_POLICY_COLORS:
            out[label] = _KNOWN_POLICY_COLORS[label]
        else:
            continue
        used.add(out[label])
    for label in sorted({lab for lab in labels if lab not in out}):
        start = zlib.crc32(str(label).encode("utf-8")) % len(_RED_SHADES)
        colour = _RED_SHADES[start]
        for k in range(len(_RED_SHADES)):
            candidate = _RED_SHADES[(start + k) % len(_RED_SHADES)]
            if candidate not in used:
                colour = candidate
                break
        out[label] = colour
        used.add(colour)
    return {label: out[label] for label in labels}


def _policy_order(labels: Sequence[str]) -> list[str]:
    """'optimal' first, then the others in the given order."""
    labels = list(labels)
    return (["optimal"] if "optimal" in labels else []) + [l for l in labels if l != "optimal"]


def _policy_linestyle(label: str) -> str:
    """Solid for 'optimal', otherwise a dash pattern (readable in greyscale too)."""
    if label == "optimal":
        return "-"
    styles = ("--", "-.", ":", (0, (5, 1, 1, 1)))
    if label in _KNOWN_POLICY_COLORS:
        return styles[list(_KNOWN_POLICY_COLORS).index(label)]
    return styles[3 if zlib.crc32(str(label).encode("utf-8")) % 2 else 1]


# --------------------------------------------------------------------------- regimes
#: Categories of :func:`fig_regime_map`: (code, name, colour). Okabe-Ito colours.
REGIMES: tuple[tuple[int, str, str], ...] = (
    (0, "none", "#d9d9d9"),
    (1, "all-GPS (p*=0)", "#e69f00"),
    (2, "all-camera (q*=0)", "#56b4e9"),
    (3, "periodic (p*=q*=1)", "#009e73"),
    (4, "mixed", "#cc79a7"),
)
_REGIME_NONE, _REGIME_GPS, _REGIME_CAMERA, _REGIME_PERIODIC, _REGIME_MIXED = range(5)


def regime_codes(p_star: np.ndarray, q_star: np.ndarray, atol: float = 1e-12) -> np.ndarray:
    """Integer regime code of each optimum, see :data:`REGIMES`.

    NaN -> 0 none; p* = 0 -> 1 all-GPS (S1 absorbing); q* = 0 -> 2 all-camera;
    p* = q* = 1 -> 3 periodic switching; anything else -> 4 mixed.
    """
    p_star = np.asarray(p_star, dtype=float)
    q_star = np.asarray(q_star, dtype=float)
    if p_star.shape != q_star.shape:
        raise ValueError(f"p_star {p_star.shape} and q_star {q_star.shape} differ in shape")
    codes = np.full(p_star.shape, _REGIME_MIXED, dtype=int)
    zero_p = np.isclose(p_star, 0.0, rtol=0, atol=atol)
    zero_q = np.isclose(q_star, 0.0, rtol=0, atol=atol)
    ones = np.isclose(p_star, 1.0, rtol=0, atol=atol) & np.isclose(q_star, 1.0, rtol=0, atol=atol)
    codes[ones] = _REGIME_PERIODIC
    codes[zero_q] = _REGIME_CAMERA
    codes[zero_p] = _REGIME_GPS
    codes[np.isnan(p_star) | np.isnan(q_star)] = _REGIME_NONE
    return codes


# --------------------------------------------------------------------------- helpers
def _new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


def _style(ax, xlabel: str | None = None, ylabel: str | None = None,
           title: str | None = None) -> None:
    if xlabel is not None:
        ax.set_xlabel(xlabel, fontsize=_FS_LABEL)
    if ylabel is not None:
        ax.set_ylabel(ylabel, fontsize=_FS_LABEL)
    if title is not None:
        ax.set_title(title, fontsize=_FS_TITLE)
    ax.tick_params(labelsize=_FS_TICK)


def _vec(name: str, x, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} values, expected {n}")
    return a


def _finite_or_nan(x: np.ndarray) -> np.ndarray:
    """+-inf -> NaN so that a diverging value is a gap in a line, not a spike."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, np.nan)


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around ascending cell centres (midpoints; end cells mirrored)."""
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _ascending(name: str, x: np.ndarray) -> None:
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError(f"{name} must be strictly increasing")


def _fmt_alpha(a: float) -> str:
    """0.4 -> '0.40', 0.425 -> '0.425': at least two decimals, exact up to 1e-6."""
    s = f"{a:.6f}".rstrip("0")
    whole, _, frac = s.partition(".")
    return f"{whole}.{frac.ljust(2, '0')}"


def _title_suffix(alpha: float | None, wait: int | None) -> str:
    parts = []
    if alpha is not None:
        parts.append(f"α = {_fmt_alpha(float(alpha))}")
    if wait is not None:
        parts.append(f"D = {int(wait)}")
    return (", " + ", ".join(parts)) if parts else ""


# --------------------------------------------------------------------------- sweep figures
def fig_optimal_policy(alpha, p_star, q_star, j_star, wait: int,
                       paper_scale: bool = False) -> Figure:
    """Paper Fig. 2 for one wait time D: p*(α), q*(α) and the optimal cost J*(α).

    p* and q* are on the left axis ([0, 1]); J* is on a right-hand axis (twinx), or,
    with ``paper_scale=True``, J*/20 on the left axis as in the paper (line label
    ``'J*/20'``). Lines are labelled ``'p*'``, ``'q*'``, ``'J*'``/``'J*/20'``; +inf
    values of J* (no optimum) are gaps.
    """
    alpha = _vec("alpha", alpha)
    n = alpha.size
    p_star = _vec("p_star", p_star, n)
    q_star = _vec("q_star", q_star, n)
    j_star = _vec("j_star", j_star, n)
    j_plot = _finite_or_nan(j_star)

    fig = _new_figure(COLUMN_WIDTH, 2.6)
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
        _style(ax, "attack probability α [-]", "p*, q*, J*/20 [-]")
    else:
        ax.set_ylim(-0.05, 1.05)
        _style(ax, "attack probability α [-]", "p*, q* [-]")
        ax2 = ax.twinx()
        (jl,) = ax2.plot(alpha, j_plot, color="tab:green", marker="^", markersize=2.5,
                         linewidth=1.2, linestyle="-.", label="J*", clip_on=False)
        handles.append(jl)
        _style(ax2, None, r"$J^* = \mathrm{tr}\,\bar{\Pi}(p^*, q^*)$ [-]")
        ax2.yaxis.label.set_color("tab:green")
        ax2.tick_params(axis="y", colors="tab:green")
    ax.set_xlim(alpha.min() if n else 0, alpha.max() if n else 1)
    none = ~np.isfinite(j_star)
    if none.any():
        handles.append(Patch(facecolor="0.85", label="no optimum"))
        edges = _edges(alpha) if np.all(np.diff(alpha) > 0) else np.r_[alpha, alpha[-1]]
        for i in np.flatnonzero(none):
            ax.axvspan(edges[i], edges[i + 1], color="0.85", linewidth=0, zorder=0)
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               fontsize=_FS_LEGEND, frameon=False)
    ax.set_title(f"Optimal policy, D = {int(wait)}", fontsize=_FS_TITLE)
    return fig


def fig_optimal_cost(alpha, wait, j_star) -> Figure:
    """Optimal cost J*(α) for every wait time D on one axes (paper Fig. 2, cost curves).

    One line per D, labelled ``'D = <d>'``; +inf (no optimum) values are gaps.
    """
    alpha = _vec("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    j_star = np.asarray(j_star, dtype=float)
    if j_star.shape != (wait.size, alpha.size):
        raise ValueError(f"j_star has shape {j_star.shape}, expected {(wait.size, alpha.size)}")
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    markers = ("o", "s", "^", "D", "v", "P", "X")
    styles = ("-", "--", "-.", ":")
    cmap_colours = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9",
                    "#000000")
    for i, d in enumerate(wait):
        ax.plot(alpha, _finite_or_nan(j_star[i]), color=cmap_colours[i % len(cmap_colours)],
                marker=markers[i % len(markers)], markersize=2.5, linewidth=1.2,
                linestyle=styles[i % len(styles)], label=f"D = {d}",
                clip_on=False)  # end markers at the x limits drawn whole
    _style(ax, "attack probability α [-]", r"$J^* = \mathrm{tr}\,\bar{\Pi}(p^*, q^*)$ [-]",
           "Optimal estimation cost")
    ax.legend(fontsize=_FS_LEGEND, title="wait time", title_fontsize=_FS_LEGEND)
    if alpha.size:
        ax.set_xlim(alpha.min(), alpha.max())
    return fig


def fig_regime_map(alpha, wait, p_star, q_star) -> Figure:
    """Categorical map of the optimal policy over (α, D), summarising paper Fig. 2.

    Cells are coloured by :func:`regime_codes` (none / all-GPS / all-camera /
    periodic / mixed, see :data:`REGIMES`); the mesh's array holds the codes, row
    by D, column by α.
    """
    alpha = _vec("alpha", alpha)
    _ascending("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    codes = regime_codes(p_star, q_star)
    if codes.shape != (wait.size, alpha.size):
        raise ValueError(f"p_star has shape {codes.shape}, expected {(wait.size, alpha.size)}")

    fig = _new_figure(COLUMN_WIDTH, 1.6 + 0.25 * wait.size)
    ax = fig.add_subplot()
    cmap = ListedColormap([c for _, _, c in REGIMES])
    norm = BoundaryNorm(np.arange(len(REGIMES) + 1) - 0.5, cmap.N)
    rows = np.arange(wait.size)
    mesh = ax.pcolormesh(_edges(alpha), _edges(rows), codes, cmap=cmap, norm=norm,
                         edgecolors="face", linewidth=0)
    mesh.set_gid("regime-mesh")
    ax.set_yticks(rows, [str(d) for d in wait])
    _style(ax, "attack probability α [-]", "wait time D [steps]", "Optimal-policy regime")
    handles = [Patch(facecolor=c, edgecolor="0.3", linewidth=0.5, label=name)
               for _, name, c in REGIMES]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=_FS_LEGEND,
               frameon=False)
    return fig


def fig_cost_heatmap(p, q, J_slice, alpha: float, wait: int, p_star, q_star) -> Figure:
    """J(p, q) for one (D, α) on a log colour scale, with the optimum (p*, q*) marked.

    ``J_slice`` is ``(n_p, n_q)``. Cells where the bound diverges (+inf) get the
    colormap's 'over' colour (grey; shown on the colorbar's extension and in the
    legend); NaN cells (p = q = 0) are left blank. The optimum is the Line2D
    labelled ``'optimum ...'``.
    """
    p = _vec("p", p)
    q = _vec("q", q)
    _ascending("p", p)
    _ascending("q", q)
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

    fig = _new_figure(COLUMN_WIDTH, 3.4)
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(_edges(p), _edges(q), data, cmap=cmap,
                         norm=LogNorm(vmin=vmin, vmax=vmax), edgecolors="face", linewidth=0,
                         rasterized=p.size * q.size > 40000)
    mesh.set_gid("cost-mesh")
    cbar = fig.colorbar(mesh, ax=ax, extend="max", pad=0.02, shrink=0.9)
    cbar.set_label("J(p, q) [-]   (grey ▲: +∞, diverges)", fontsize=_FS_LABEL)
    cbar.ax.tick_params(which="both", labelsize=_FS_TICK)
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
    ax.set_xlim(_edges(p)[0], _edges(p)[-1])
    ax.set_ylim(_edges(q)[0], _edges(q)[-1])
    ax.set_aspect("equal" if np.ptp(_edges(p)) == np.ptp(_edges(q)) else "auto")
    _style(ax, "p (S1 → S2) [-]", "q (S2 → S1) [-]",
           f"J(p, q){_title_suffix(alpha, wait)}")
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=_FS_LEGEND,
               frameon=False)
    return fig


# --------------------------------------------------------------------------- simulate figures
def fig_trajectories(time, reference, positions: Mapping[str, np.ndarray], alpha,
                     wait) -> Figure:
    """Paper Figs. 3-4: reference circle (dashed black) and one run per policy.

    Left a 3-D view (mpl_toolkits.mplot3d), right the top (x-y) view; each policy's
    line is labelled with the policy name and coloured by :func:`policy_colors`.
    ``positions[label]`` is ``(steps+1, 3)``, or ``(steps+1, 2)`` for a planar reference
    (a generic plant's two reference states: the top view alone).
    """
    time = _vec("time", time)
    reference = np.asarray(reference, dtype=float)
    k = reference.shape[1] if reference.ndim == 2 else 0
    if reference.shape != (time.size, k) or k not in (2, 3):
        raise ValueError(f"reference has shape {reference.shape}, expected {(time.size, 3)}")
    labels = _policy_order(positions)
    colours = policy_colors(labels)

    fig = _new_figure(DOUBLE_WIDTH if k == 3 else COLUMN_WIDTH, 3.4)
    if k == 3:
        fig.get_layout_engine().set(wspace=0.12)
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        ax2 = fig.add_subplot(1, 2, 2)
        ax3.plot(reference[:, 0], reference[:, 1], reference[:, 2], **_REFERENCE_STYLE)
    else:
        ax3 = None
        ax2 = fig.add_subplot()
    ax2.plot(reference[:, 0], reference[:, 1], **_REFERENCE_STYLE)
    for label in labels:
        pos = np.asarray(positions[label], dtype=float)
        if pos.shape != reference.shape:
            raise ValueError(f"positions[{label!r}] has shape {pos.shape}, "
                             f"expected {reference.shape}")
        style = dict(color=colours[label], linestyle=_policy_linestyle(label),
                     linewidth=1.3 if label == "optimal" else 1.0, label=label)
        if ax3 is not None:
            ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], **style)
        ax2.plot(pos[:, 0], pos[:, 1], **style)
    if ax3 is None:
        ax2.set_aspect("equal", adjustable="datalim")
        _style(ax2, "first reference state", "second reference state", "trajectories")
        fig.suptitle(f"Trajectories{_title_suffix(alpha, wait)}", fontsize=_FS_TITLE + 1)
        same = _coincident_groups({k_: np.asarray(positions[k_], float) for k_ in labels},
                                  labels)
        long = max(len(x) for x in labels) > 16  # e.g. P=[[...]]: one entry per line
        fig.legend(handles=_legend_lines(ax2.get_lines(), same), loc="outside lower center",
                   ncols=1 if long else min(len(labels) + 1, 4), fontsize=_FS_LEGEND,
                   frameon=False)
        return fig
    ax3.set_xlabel("x [m]", fontsize=_FS_LABEL)
    ax3.set_ylabel("y [m]", fontsize=_FS_LABEL)
    ax3.set_zlabel("z [m]", fontsize=_FS_LABEL)
    ax3.tick_params(labelsize=_FS_TICK)
    ax3.set_title("3-D view", fontsize=_FS_TITLE)
    try:
        ax3.set_aspect("equalxy")
    except (NotImplementedError, ValueError):  # pragma: no cover - old matplotlib
        pass
    ax3.set_box_aspect(None, zoom=0.85)
    ax2.set_aspect("equal", adjustable="datalim")
    _style(ax2, "x [m]", "y [m]", "top view (x-y)")
    fig.suptitle(f"UAV trajectories{_title_suffix(alpha, wait)}", fontsize=_FS_TITLE + 1)
    same = _coincident_groups({k: np.asarray(positions[k], float) for k in labels}, labels)
    fig.legend(handles=_legend_lines(ax2.get_lines(), same), loc="outside lower center",
               ncols=min(len(labels) + 1, 6), fontsize=_FS_LEGEND, frameon=False)
    return fig


def fig_tracking_error(time, errors: Mapping[str, np.ndarray], alpha=None,
                       wait=None) -> Figure:
    """Tracking error over time (complements Figs. 3-4): mean and 5-95 % band per policy.

    ``errors[label]`` is ``(runs, steps+1)`` Euclidean position error [m]. The mean
    is the Line2D labelled with the policy; the band is a fill (PolyCollection) with
    gid ``'band-<label>'``.
    """
    time = _vec("time", time)
    labels = _policy_order(errors)
    colours = policy_colors(labels)
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    runs = set()
    for label in labels:
        e = np.asarray(errors[label], dtype=float)
        if e.ndim == 1:
            e = e[None, :]
        if e.shape[1] != time.size:
            raise ValueError(f"errors[{label!r}] has {e.shape[1]} steps, expected {time.size}")
        runs.add(e.shape[0])
        lo, hi = np.percentile(e, [5, 95], axis=0)
        band = ax.fill_between(time, lo, hi, color=colours[label], alpha=0.2, linewidth=0)
        band.set_gid(f"band-{label}")
        # optimal wider, under the others' dashes: it shows even where the means coincide
        ax.plot(time, e.mean(axis=0), color=colours[label], linestyle=_policy_linestyle(label),
                linewidth=2.0 if label == "optimal" else 1.1, label=label)
    nruns = f" over {runs.pop()} runs" if len(runs) == 1 else ""
    _style(ax, "time [s]", "position error [m]",
           f"Tracking error{_title_suffix(alpha, wait)}\n(line: mean, band: 5–95 %{nruns})")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(bottom=0)
    same = _coincident_groups({k: np.asarray(errors[k], float) for k in labels}, labels)
    fig.legend(handles=_legend_lines(ax.get_lines(), same), loc="outside lower center",
               ncols=min(len(labels), 3), fontsize=_FS_LEGEND, frameon=False)
    return fig


def fig_cost_distribution(costs: Mapping[str, np.ndarray], alpha=None, wait=None) -> Figure:
    """Distribution of the realised cost over runs: one box per policy.

    Box = quartiles, line = median, whiskers = 5-95 %; non-finite costs are left out
    and counted in the tick label.
    """
    labels = _policy_order(costs)
    colours = policy_colors(labels)
    data, ticks = [], []
    for label in labels:
        c = np.asarray(costs[label], dtype=float).ravel()
        bad = int((~np.isfinite(c)).sum())
        data.append(c[np.isfinite(c)])
        ticks.append(label + (f"\n({bad} diverged)" if bad else ""))
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    positions = np.arange(1, len(labels) + 1)
    bp = ax.boxplot(data, positions=positions, whis=(5, 95), patch_artist=True,
                    widths=0.6, showfliers=True)
    for label, box, med in zip(labels, bp["boxes"], bp["medians"]):
        box.set_facecolor(colours[label])
        box.set_alpha(0.8)
        box.set_edgecolor("black")
        box.set_label(label)
        med.set_color("white" if label == "optimal" else "black")
        med.set_gid(f"median-{label}")
    for flier, label in zip(bp["fliers"], labels):
        flier.set_markeredgecolor(colours[label])
        flier.set_markersize(3)
    ax.set_xticks(positions, ticks)
    _style(ax, "policy", "cost [-]",
           f"Realised cost{_title_suffix(alpha, wait)}\n(box: quartiles, whiskers: 5–95 %)")
    return fig


def _legend_lines(lines, groups: Mapping[str, tuple[int, int, str]]) -> list[Line2D]:
    """Legend proxies of ``lines``; a line whose data equal an earlier one's is listed as
    '<label> (= <first>)', so a reader knows why it lies on top of it."""
    out = []
    for ln in lines:
        label = ln.get_label()
        k, _n, first = groups.get(label, (0, 1, label))
        out.append(Line2D([], [], color=ln.get_color(), linestyle=ln.get_linestyle(),
                          linewidth=ln.get_linewidth(),
                          label=label if k == 0 else f"{label} (= {first})"))
    return out


def _coincident_groups(values: Mapping[str, np.ndarray], labels: Sequence[str]) -> dict[str, tuple[int, int, str]]:
    """For each label: (k, n, first): it is the k-th of n labels whose arrays are exactly
    equal (e.g. 'optimal' and 'gps' when p* = 0, q* = 1: common random numbers make the
    runs identical), ``first`` the first of them in ``labels``."""
    out: dict[str, tuple[int, int, str]] = {}
    groups: list[list[str]] = []
    for label in labels:
        for g in groups:
            if np.array_equal(values[g[0]], values[label], equal_nan=True):
                g.append(label)
                break
        else:
            groups.append([label])
    for g in groups:
        for k, label in enumerate(g):
            out[label] = (k, len(g), g[0])
    return out


#: z-orders of fig_covariance: the bounds are drawn over the means.
_Z_MEAN, _Z_BOUND = 2.0, 3.0
_BOUND_DASH = 5.0


def _bound_style(k: int, n: int) -> dict:
    """Dashed with a white halo, so a bound shows over a mean of its own colour; n equal
    bounds alternate their dashes (k-th offset by k dashes), so every colour shows."""
    from matplotlib import patheffects

    dashes = (_BOUND_DASH, 3.0) if n == 1 else (_BOUND_DASH, _BOUND_DASH * (n - 1))
    return dict(linestyle=(k * _BOUND_DASH, dashes), linewidth=1.2, zorder=_Z_BOUND,
                path_effects=[patheffects.withStroke(linewidth=2.4, foreground="white")])


def fig_covariance(time, trace_cov: Mapping[str, np.ndarray], j_bound: Mapping[str, float],
                   alpha=None, wait=None) -> Figure:
    """Mean tr(Π_k) over runs against the bound J = tr(Π̄) of eqs. (22)-(23).

    Per policy: the mean is the solid Line2D labelled ``label``; its bound is a
    horizontal dashed line of the same colour labelled ``'<label> bound'`` (omitted if
    +inf/NaN), drawn over the means with a white halo (a policy whose mean sits on its
    bound, e.g. camera-only, still shows both). Policies with identical means (e.g.
    'optimal' and 'gps' at p* = 0, q* = 1) are drawn widest first, so each shows as a
    band around the next; equal bounds alternate their dashes.
    """
    time = _vec("time", time)
    labels = _policy_order(trace_cov)
    colours = policy_colors(labels)
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    means = {}
    for label in labels:
        t = np.asarray(trace_cov[label], dtype=float)
        if t.ndim == 1:
            t = t[None, :]
        if t.shape[1] != time.size:
            raise ValueError(f"trace_cov[{label!r}] has {t.shape[1]} steps, expected {time.size}")
        means[label] = t.mean(axis=0)
    same_mean = _coincident_groups(means, labels)
    legend = []
    for label in labels:
        k, n, first = same_mean[label]
        (line,) = ax.plot(time, means[label], color=colours[label], label=label,
                          linewidth=1.2 + 1.6 * (n - 1 - k), zorder=_Z_MEAN + 0.01 * k,
                          solid_capstyle="butt")
        legend.append(Line2D([], [], color=colours[label], linewidth=line.get_linewidth(),
                             label=label if k == 0 else f"{label} (= {first})"))
    finite = {label: float(j_bound.get(label, np.nan)) for label in labels}
    finite = {label: b for label, b in finite.items() if np.isfinite(b)}
    same_bound = _coincident_groups({k: np.array(v) for k, v in finite.items()}, list(finite))
    for label, b in finite.items():
        k, n, _first = same_bound[label]
        ax.axhline(b, color=colours[label], label=f"{label} bound", **_bound_style(k, n))
    if finite:  # axhline does not autoscale: keep every bound inside the axes
        lo, hi = ax.get_ylim()
        lo, hi = min(lo, min(finite.values())), max(hi, max(finite.values()))
        pad = 0.05 * (hi - lo if hi > lo else 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    _style(ax, "time [s]", r"mean tr($\Pi_k$) [-]",
           f"Estimation error covariance{_title_suffix(alpha, wait)}\n"
           r"(solid: mean over runs, dashed: bound tr$\,\bar{\Pi}$)")
    ax.set_xlim(time[0], time[-1])
    legend.append(Line2D([], [], color="black", label="bound (same colour)",
                         **{k: v for k, v in _bound_style(0, 1).items() if k != "zorder"}))
    fig.legend(handles=legend, loc="outside lower center", ncols=2,
               fontsize=_FS_LEGEND, frameon=False)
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


def sweep_figures(alpha, wait, p, q, J, p_star, q_star, j_star,
                  alphas: Sequence[float] | None = None,
                  paper_scale: bool = False) -> dict[str, Figure]:
    """All figures of a sweep: paper Fig. 2 per D, J*(α), regime map, J(p, q) heatmaps.

    Keys: ``'fig2-D<d>'`` per wait time, ``'optimal-cost'``, ``'regime-map'``, and
    ``'heatmap-D<d>-alpha<a>'`` (``a`` with at least two decimals, e.g. ``0.40``) per
    wait time and per α in ``alphas``. ``alphas`` defaults to 3-4 of the sweep's own
    α values spread over the transition region (where the optimal regime changes
    for some D). A requested α not held by the sweep (tolerance 1e-9) raises
    :class:`ValueError` naming the nearest held value.
    """
    alpha = _vec("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    p = _vec("p", p)
    q = _vec("q", q)
    J = np.asarray(J, dtype=float)
    shape = (wait.size, alpha.size, p.size, q.size)
    if J.shape != shape:
        raise ValueError(f"J has shape {J.shape}, expected (n_D, n_alpha, n_p, n_q) = {shape}")
    p_star = np.asarray(p_star, dtype=float)
    q_star = np.asarray(q_star, dtype=float)
    j_star = np.asarray(j_star, dtype=float)
    for name, arr in (("p_star", p_star), ("q_star", q_star), ("j_star", j_star)):
        if arr.shape != shape[:2]:
            raise ValueError(f"{name} has shape {arr.shape}, expected (n_D, n_alpha) = {shape[:2]}")

    if alphas is None:
        idx = _default_alpha_indices(regime_codes(p_star, q_star))
    else:
        idx = [_nearest_index(alpha, float(a)) for a in alphas]

    figs: dict[str, Figure] = {}
    for i, d in enumerate(wait):
        figs[f"fig2-D{d}"] = fig_optimal_policy(alpha, p_star[i], q_star[i], j_star[i], int(d),
                                                paper_scale=paper_scale)
    figs["optimal-cost"] = fig_optimal_cost(alpha, wait, j_star)
    figs["regime-map"] = fig_regime_map(alpha, wait, p_star, q_star)
    for i, d in enumerate(wait):
        for k in idx:
            figs[f"heatmap-D{d}-alpha{_fmt_alpha(alpha[k])}"] = fig_cost_heatmap(
                p, q, J[i, k], float(alpha[k]), int(d), p_star[i, k], q_star[i, k])
    return figs


def simulate_figures(time, reference, policies: Mapping[str, Mapping[str, np.ndarray | float]],
                     alpha, wait) -> dict[str, Figure]:
    """All figures of a simulation: ``'trajectories'`` (Figs. 3-4, first run of each
    policy), ``'tracking-error'``, ``'cost'`` and ``'covariance'``.

    ``policies[label]`` holds ``position`` (runs, steps+1, 3), ``error`` and
    ``trace_cov`` (runs, steps+1), ``cost`` (runs,), ``J_bound``, ``p``, ``q``.
    """
    missing = {label: sorted({"position", "error", "trace_cov", "cost", "J_bound"} - set(d))
               for label, d in policies.items()}
    missing = {k: v for k, v in missing.items() if v}
    if missing:
        raise ValueError(f"policies missing keys: {missing}")
    positions = {}
    for label, d in policies.items():
        pos = np.asarray(d["position"], dtype=float)
        positions[label] = pos[0] if pos.ndim == 3 else pos
    return {
        "trajectories": fig_trajectories(time, reference, positions, alpha, wait),
        "tracking-error": fig_tracking_error(
            time, {k: d["error"] for k, d in policies.items()}, alpha, wait),
        "cost": fig_cost_distribution({k: d["cost"] for k, d in policies.items()}, alpha, wait),
        "covariance": fig_covariance(
            time, {k: d["trace_cov"] for k, d in policies.items()},
            {k: float(d["J_bound"]) for k, d in policies.items()}, alpha, wait),
    }


def fig_burstiness(alpha, wait, results: Mapping[float, Mapping[str, np.ndarray]]) -> Figure:
    """What burstiness does at the same average jam rate (issue 11, Section VI).

    ``results`` maps the jammer's correlation c to that sweep's ``J_star``, ``p_star``,
    ``q_star`` (each (n_D, n_alpha)) on common ``alpha`` and ``wait`` axes. Top row: J*(α)
    per D, one line per c; bottom row: the optimal policy's share of time on the camera,
    (D+1) p* / (q* + (D+1) p*).
    """
    alpha = _vec("alpha", alpha)
    wait = np.asarray(wait).astype(int).ravel()
    colours = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00")
    styles = ("-", "--", "-.", ":", (0, (1, 1)))
    fig = _new_figure(max(COLUMN_WIDTH, 2.4 * wait.size), 4.4)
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
            axes[0, col].plot(alpha, _finite_or_nan(j_star[col]), **style)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = (d + 1) * p_star[col] / (q_star[col] + (d + 1) * p_star[col])
            axes[1, col].plot(alpha, share, drawstyle="steps-mid", **style)
        _style(axes[0, col], None, r"$J^*$ [-]" if col == 0 else None, f"D = {d}")
        _style(axes[1, col], "average jam rate α [-]",
               "camera share of time [-]" if col == 0 else None)
        axes[1, col].set_ylim(-0.04, 1.04)
        axes[1, col].set_xlim(alpha.min(), alpha.max())
    axes[0, 0].legend(fontsize=_FS_LEGEND, title="burst memory", title_fontsize=_FS_LEGEND)
    return fig


# --------------------------------------------------------------------------- optimize figures
#: Colours of the optimize regime codes for N = 2 (same colours as :data:`REGIMES`):
#: 0 none, 1 all-GPS, 2 all-camera, 3 mixed, 7 periodic.
_OPT_COLORS_2 = {0: "#d9d9d9", 1: "#e69f00", 2: "#56b4e9", 3: "#cc79a7", 7: "#009e73"}
_SENSOR_COLORS = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000")


def _regime_colors(codes: Sequence[int], n_sensors: int) -> dict[int, str]:
    if n_sensors == 2 and set(codes) <= set(_OPT_COLORS_2):
        return {c: _OPT_COLORS_2[c] for c in codes}
    cmap = colormaps["tab20"]
    out, k = {}, 0
    for c in sorted(codes):
        if c == 0:
            out[c] = "#d9d9d9"
        else:
            out[c] = cmap(k % 20)
            k += 1
    return out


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
    ax2.tick_params(axis="y", colors="tab:green", labelsize=_FS_TICK)
    return [h for h in ax.get_lines() if not h.get_label().startswith("_")] + [jl], ax2


def fig_optimize_policy(alpha, p_star, q_star, j_star, wait: int, boundaries=(),
                        p_grid=None, q_grid=None, grid_alpha=None) -> Figure:
    """The refined Fig. 2 for one D: continuous p*(α), q*(α) (lines), J*(α) on a right
    axis, the regime boundaries as dotted vertical lines and, when given, the grid
    optimum (p_grid, q_grid) as markers at ``grid_alpha`` (default ``alpha``). ``alpha``
    need not be the axis: :func:`optimize_figures` adds both ends of every boundary
    bracket, so a jump is drawn at its exact place. With boundaries, a second panel
    zooms on them (from 0.01 below the first to 0.01 above the last). Lines are labelled
    ``'p*'``, ``'q*'``, ``'J*'``; markers ``'p* grid'``, ``'q* grid'``; +inf values of
    J* are gaps."""
    alpha = _vec("alpha", alpha)
    n = alpha.size
    p_star = _vec("p_star", p_star, n)
    q_star = _vec("q_star", q_star, n)
    j_plot = _finite_or_nan(_vec("j_star", j_star, n))
    bnds = np.asarray(boundaries, dtype=float).ravel()
    markers = p_grid is not None and q_grid is not None
    ga = alpha if grid_alpha is None else _vec("grid_alpha", grid_alpha)
    pg = _vec("p_grid", p_grid, ga.size) if markers else None
    qg = _vec("q_grid", q_grid, ga.size) if markers else None
    zoom = bnds.size > 0 and n > 0
    fig = _new_figure(DOUBLE_WIDTH if zoom else COLUMN_WIDTH, 2.8)
    axes = fig.subplots(1, 2) if zoom else [fig.add_subplot()]
    handles, ax2 = _draw_policy(axes[0], alpha, p_star, q_star, j_plot, bnds, ga, pg, qg,
                                markers)
    _style(axes[0], "attack probability α [-]", "p*, q* [-]",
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
        _style(axes[1], "attack probability α [-]", None, "transition (zoom)")
        _style(ax2z, None, r"$J^*$ [-]")
        ax2z.yaxis.label.set_color("tab:green")
        handles.append(Line2D([], [], color="0.4", linestyle=":", linewidth=0.8,
                              label="boundary"))
    else:
        _style(ax2, None, r"$J^* = \mathrm{tr}\,\bar{\Pi}(p^*, q^*)$ [-]")
        ax2.yaxis.label.set_color("tab:green")
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=_FS_LEGEND, frameon=False)
    return fig


# --------------------------------------------------------------------------- defences (issue 13)


def fig_robust(alpha, j_star, curves: Mapping[str, np.ndarray], low: float, high: float,
               wait: int) -> Figure:
    """J(alpha) of fixed policies (e.g. ``'minimax regret'``, ``'worst case'``) next to
    J*(alpha) over [low, high] (shaded). ``alpha`` (n,), ``j_star`` (n,), each curve (n,);
    the J* line has gid ``'J_star'``, each curve's line is labelled with its key."""
    alpha = _vec("alpha", alpha)
    j_star = _vec("j_star", j_star, alpha.size)
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    ax.axvspan(low, high, color="0.9", linewidth=0, zorder=0)
    line, = ax.plot(alpha, _finite_or_nan(j_star), color="black", linewidth=1.4,
                    label="J*(α) (α known)")
    line.set_gid("J_star")
    shades = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
    for i, (label, jj) in enumerate(curves.items()):
        ax.plot(alpha, _finite_or_nan(_vec(label, jj, alpha.size)), color=shades[i % 4],
                linestyle=("--", ":", "-.", "-")[i % 4], linewidth=1.2, label=label)
    _style(ax, "attack probability α", "J_est",
           f"Robust policies for α in [{low:g}, {high:g}], D = {int(wait)}")
    ax.set_xlim(alpha[0], alpha[-1])
    fig.legend(handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=_FS_LEGEND, frameon=False)
    return fig


def regime_segments(alpha, regime_row, boundary_alpha=(), boundary_above=()) -> list[tuple[float, float, int]]:
    """The regime of one D along α as segments [(start, end, code)]: from the first α
    (its regime) to the first boundary, then each boundary's regime above it up to the
    next. Without boundaries, segments follow the α axis (cell edges half-way)."""
    alpha = _vec("alpha", alpha)
    row = np.asarray(regime_row).astype(int).ravel()
    ba = np.asarray(boundary_alpha, dtype=float).ravel()
    bc = np.asarray(boundary_above).astype(int).ravel()
    order = np.argsort(ba, kind="stable")
    ba, bc = ba[order], bc[order]
    if not alpha.size:
        return []
    edges = _edges(alpha) if alpha.size > 1 else np.array([alpha[0] - 0.005, alpha[0] + 0.005])
    lo, hi = float(min(alpha[0], edges[0])), float(max(alpha[-1], edges[-1]))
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

    alpha = _vec("alpha", alpha)
    _ascending("alpha", alpha)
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
    colors = _regime_colors(present, n_sensors)
    fig = _new_figure(COLUMN_WIDTH, 1.7 + 0.25 * wait.size)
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
    _style(ax, "attack probability α [-]", "wait time D [steps]",
           "Optimal-policy regime (refined)")
    handles = [Patch(facecolor=colors[c], edgecolor="0.3", linewidth=0.5,
                     label=str(names.get(c, c))) for c in present]
    if ba.size:
        handles.append(Line2D([], [], color="black", linewidth=0.8, label="exact boundary"))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=_FS_LEGEND,
               frameon=False)
    return fig


def fig_sensor_usage(alpha, usage, wait: int, boundaries=()) -> Figure:
    """Stationary share of time on each sensor (its waits included) under the optimal
    policy against α, one line per sensor (labels ``'S1'``, ``'S2'``, ...), boundaries
    dotted."""
    alpha = _vec("alpha", alpha)
    usage = np.asarray(usage, dtype=float)
    if usage.ndim != 2 or usage.shape[0] != alpha.size:
        raise ValueError(f"usage has shape {usage.shape}, expected ({alpha.size}, N)")
    fig = _new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    for s in range(usage.shape[1]):
        ax.plot(alpha, usage[:, s], color=_SENSOR_COLORS[s % len(_SENSOR_COLORS)],
                linewidth=1.3, linestyle=("-", "--", "-.", ":")[s % 4], label=f"S{s + 1}")
    for b in np.asarray(boundaries, dtype=float).ravel():
        ax.axvline(b, color="0.4", linestyle=":", linewidth=0.8, zorder=0)
    ax.set_ylim(-0.05, 1.05)
    if alpha.size:
        ax.set_xlim(alpha.min(), alpha.max())
    _style(ax, "attack probability α [-]", "share of time [-]",
           f"Sensor usage of the optimal policy, D = {int(wait)}")
    ax.legend(fontsize=_FS_LEGEND, ncols=min(usage.shape[1], 4))
    return fig


def optimize_figures(alpha, wait, policy, J_star, usage, regime, x_grid,
                     names: Mapping[int, str], boundary_wait=(), boundary_alpha=(),
                     boundary_above=(), grid_markers: bool = False,
                     boundary_brackets=None, boundary_points=None,
                     samples: Mapping[str, np.ndarray] | None = None) -> dict[str, Figure]:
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
    alpha = _vec("alpha", alpha)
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
                a_, p_, q_, j_, int(d), mine, pg, qg, grid_alpha=alpha)
        else:
            figs[f"optimize-usage-D{d}"] = fig_sensor_usage(alpha, usage[i], int(d), mine)
    figs["optimize-regime-map"] = fig_optimize_regime_map(alpha, wait, regime, names, n, bw, ba,
                                                          boundary_above)
    return figs


def fig_adaptive_estimate(time, alpha_true, alpha_hat) -> Figure:
    """The adaptive policy's estimate alpha_hat (mean and 5-95 % band over runs) against
    the true alpha_k. ``time`` (steps,) [s]; ``alpha_true`` (steps,); ``alpha_hat``
    (runs, steps). Band gid ``'band-alpha_hat'``; lines labelled."""
    time = _vec("time", time)
    alpha_true = _vec("alpha_true", alpha_true, time.size)
    ah = np.asarray(alpha_hat, dtype=float)
    if ah.ndim != 2 or ah.shape[1] != time.size:
        raise ValueError(f"alpha_hat has shape {ah.shape}, expected (runs, {time.size})")
    fig = _new_figure(COLUMN_WIDTH, 2.4)
    ax = fig.add_subplot()
    lo, hi = np.percentile(ah, [5, 95], axis=0)
    band = ax.fill_between(time, lo, hi, color=OPTIMAL_COLOR, alpha=0.25, linewidth=0)
    band.set_gid("band-alpha_hat")
    ax.plot(time, ah.mean(axis=0), color=OPTIMAL_COLOR, linewidth=1.2, label="α̂ (mean)")
    ax.plot(time, alpha_true, color="black", linestyle="--", linewidth=1.0, label="true α")
    _style(ax, "time [s]", "attack probability",
           f"In-flight estimate of α\n(line: mean, band: 5–95 % over {ah.shape[0]} runs)")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(-0.02, 1.02)
    fig.legend(handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=_FS_LEGEND, frameon=False)
    return fig


def fig_adaptive_policy(time, policy) -> Figure:
    """The adaptive policy over time: mean p_k and q_k over runs with 5-95 % bands.
    ``policy`` (runs, steps, 2). Lines with gid ``'p'`` and ``'q'``."""
    time = _vec("time", time)
    pol = np.asarray(policy, dtype=float)
    if pol.ndim != 3 or pol.shape[1:] != (time.size, 2):
        raise ValueError(f"policy has shape {pol.shape}, expected (runs, {time.size}, 2)")
    fig = _new_figure(COLUMN_WIDTH, 2.4)
    ax = fig.add_subplot()
    for k, (name, colour, text) in enumerate((("p", "#d62728", "p (GPS → camera)"),
                                              ("q", OPTIMAL_COLOR, "q (camera → GPS)"))):
        lo, hi = np.percentile(pol[..., k], [5, 95], axis=0)
        band = ax.fill_between(time, lo, hi, color=colour, alpha=0.2, linewidth=0)
        band.set_gid(f"band-{name}")
        line, = ax.plot(time, pol[..., k].mean(axis=0), color=colour, linewidth=1.2, label=text)
        line.set_gid(name)
    _style(ax, "time [s]", "switching probability",
           f"Adaptive policy over time\n(line: mean, band: 5–95 % over {pol.shape[0]} runs)")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(-0.02, 1.02)
    fig.legend(handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=_FS_LEGEND, frameon=False)
    return fig


def defence_figures(time, alpha_true, adaptive: Mapping[str, Mapping[str, np.ndarray]]
                    ) -> dict[str, Figure]:
    """The simulate file's defence figures: per adaptive label ``'<label>-alpha-hat'`` and
    ``'<label>-policy'``. ``time`` (steps+1,) as in /simulate (the chain uses the first
    steps); ``alpha_true`` (steps,) or None (then the estimate is drawn against NaN)."""
    time = _vec("time", time)
    figs = {}
    for label, d in adaptive.items():
        ah = np.asarray(d["alpha_hat"], dtype=float)
        t = time[:ah.shape[1]]
        at = np.full(t.size, np.nan) if alpha_true is None else alpha_true
        figs[f"{label}-alpha-hat"] = fig_adaptive_estimate(t, at, ah)
        figs[f"{label}-policy"] = fig_adaptive_policy(t, d["policy"])
    return figs
