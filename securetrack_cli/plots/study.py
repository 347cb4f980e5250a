"""The figures of a study file, per parameter (the other parameters at their first
values): the regime map over (alpha, the parameter) per D with the break-even values on
it, J* against the parameter at a few alpha, and the break-even curve (the parameter value
where the regime changes, against alpha). Regimes are coloured as in
:mod:`securetrack_cli.plots.style`."""
from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..data.study import StudyData
from .style import (COLUMN_WIDTH, DOUBLE_WIDTH, FS_LEGEND, SENSOR_COLORS, cell_edges,
                    finite_or_nan, new_figure, regime_colors, style_axes)

__all__ = ["fig_study_regime_map", "fig_study_j_star", "fig_study_break_even",
           "study_figures"]

#: At most this many alpha curves on the J* figure.
MAX_ALPHA_CURVES = 5
ALPHA_LABEL = "attack probability α [-]"


def _along(data: StudyData, j: int, arr: np.ndarray) -> np.ndarray:
    """``arr`` (*shape, ...) along parameter j, the others at their first value."""
    if data.paired:
        return arr
    index = tuple(slice(None) if k == j else 0 for k in range(len(data.shape)))
    return arr[index]


def _axis(data: StudyData, j: int) -> np.ndarray:
    return np.asarray(data.values[data.parameters[j]], float)


def _rows(data: StudyData, j: int) -> dict:
    """The break-even rows of parameter j whose other parameters are at their first
    values."""
    b = data.break_even
    keep = np.asarray(b["parameter"]) == j
    if not data.paired and len(data.shape) > 1:
        first = [np.unravel_index(int(p), data.shape) for p in b["point"]]
        keep &= np.array([all(ix[k] == 0 for k in range(len(ix)) if k != j)
                          for ix in first], dtype=bool).reshape(keep.shape)
    return {k: np.asarray(v)[keep] for k, v in b.items()}


def fig_study_regime_map(data: StudyData, j: int, label: str) -> Figure:
    """Regime of the optimum over (alpha, parameter j), one panel per D, with the
    break-even values as black points (patches carry gid ``'regime-<code>'``)."""
    values, alpha = _axis(data, j), np.asarray(data.alpha, float)
    regime = _along(data, j, data.regime)  # (n_j, n_D, n_alpha)
    present = sorted({int(c) for c in np.unique(regime)})
    colors = regime_colors(present, data.n_sensors)
    rows = _rows(data, j)
    n_d = len(data.wait)
    fig = new_figure(DOUBLE_WIDTH if n_d > 1 else COLUMN_WIDTH, 2.6)
    axes = fig.subplots(1, n_d, squeeze=False)[0]
    logy = bool(np.all(values > 0) and values.size > 2 and values[-1] / values[0] >= 10)
    for i, ax in enumerate(axes):
        codes = regime[:, i, :]
        for c in present:
            mask = np.where(codes == c, 1.0, np.nan)
            if np.isnan(mask).all():
                continue
            ax.pcolormesh(cell_edges(alpha), cell_edges(values), mask,
                          cmap=_single(colors[c]), vmin=0, vmax=1, gid=f"regime-{c}",
                          shading="flat")
        here = rows["wait"] == data.wait[i]
        ax.plot(rows["alpha"][here], np.where(np.isfinite(rows["value"][here]),
                                              rows["value"][here],
                                              0.5 * (rows["value_lo"][here]
                                                     + rows["value_hi"][here])),
                linestyle="none", marker="o", markersize=3, color="black", gid="break-even")
        if logy:
            ax.set_yscale("log")
        style_axes(ax, ALPHA_LABEL, label if i == 0 else None, f"D = {int(data.wait[i])}")
    handles = [Patch(facecolor=colors[c], edgecolor="0.3", linewidth=0.5,
                     label=str(data.regime_names.get(c, c))) for c in present]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(4, len(handles)),
               fontsize=FS_LEGEND, frameon=False)
    fig.suptitle("Optimal-policy regime over the study", fontsize=9)
    return fig


def _single(color):
    from matplotlib.colors import ListedColormap

    return ListedColormap([color])


def fig_study_j_star(data: StudyData, j: int, label: str) -> Figure:
    """J* against parameter j at up to MAX_ALPHA_CURVES alpha, one panel per D."""
    values, alpha = _axis(data, j), np.asarray(data.alpha, float)
    j_star = _along(data, j, data.J_star)
    picks = np.unique(np.linspace(0, len(alpha) - 1, min(MAX_ALPHA_CURVES, len(alpha)))
                      .round().astype(int))
    n_d = len(data.wait)
    fig = new_figure(DOUBLE_WIDTH if n_d > 1 else COLUMN_WIDTH, 2.6)
    axes = fig.subplots(1, n_d, squeeze=False)[0]
    for i, ax in enumerate(axes):
        for n, k in enumerate(picks):
            ax.plot(values, finite_or_nan(j_star[:, i, k]), marker=".",
                    color=SENSOR_COLORS[n % len(SENSOR_COLORS)], linewidth=1.2,
                    label=f"α = {alpha[k]:g}")
        style_axes(ax, label, "J* = tr(Π̄*)" if i == 0 else None, f"D = {int(data.wait[i])}")
    axes[0].legend(fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_study_break_even(data: StudyData, j: int, label: str) -> Figure:
    """The break-even value of parameter j against alpha: one line per D and regime
    change (from the S1-only regime solid, the others dashed)."""
    rows = _rows(data, j)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    names = data.regime_names
    for n, d in enumerate(data.wait):
        here = rows["wait"] == d
        pairs = sorted({(int(a), int(b)) for a, b in zip(rows["regime_below"][here],
                                                        rows["regime_above"][here])})
        for below, above in pairs:
            sel = here & (rows["regime_below"] == below) & (rows["regime_above"] == above)
            order = np.argsort(rows["alpha"][sel])
            value = np.where(np.isfinite(rows["value"][sel]), rows["value"][sel],
                             0.5 * (rows["value_lo"][sel] + rows["value_hi"][sel]))
            ax.plot(rows["alpha"][sel][order], value[order], marker="o", markersize=3,
                    linestyle="-" if below == 1 else "--",
                    color=SENSOR_COLORS[n % len(SENSOR_COLORS)],
                    label=f"D = {int(d)}: {names.get(below, below)} → "
                          f"{names.get(above, above)}")
    style_axes(ax, ALPHA_LABEL, label, "Break-even value")
    if ax.lines:
        ax.legend(fontsize=FS_LEGEND - 1, frameon=False)
    return fig


def slug(path: str) -> str:
    """A parameter path as a file-name part."""
    return re.sub(r"[^A-Za-z0-9_]+", "-", path).strip("-")


def study_figures(data: StudyData, labels: Mapping[str, str] | None = None) -> dict:
    """{name: Figure} of a study: per parameter (the first alone for a paired study) its
    regime map, J* and break-even figures; ``labels`` {path: axis label} (default the
    path)."""
    labels = dict(labels or {})
    out = {}
    count = 1 if data.paired else len(data.parameters)
    for j in range(count):
        path = data.parameters[j]
        label = labels.get(path, path)
        s = slug(path)
        out[f"study-regime-{s}"] = fig_study_regime_map(data, j, label)
        out[f"study-J-{s}"] = fig_study_j_star(data, j, label)
        out[f"study-break-even-{s}"] = fig_study_break_even(data, j, label)
    return out
