"""The figures of a stealth file: the trade-off J_est against the steady reach over the
(p, q) grid with its Pareto frontier, the jamming-optimal and the chosen policy marked
(:func:`fig_frontier`), and the reach over time per policy, mean and 95th percentile over
runs (:func:`fig_reach`); :func:`stealth_figures` makes both."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..model.naming import BOUND
from .style import (COLUMN_WIDTH, FS_LEGEND, new_figure, policy_colors, policy_linestyle,
                    policy_order, style_axes)

__all__ = ["fig_frontier", "fig_reach", "stealth_figures"]


def fig_reach(time, labels, reach_mean: np.ndarray, reach_p95: np.ndarray) -> Figure:
    """The clairvoyant reach over time per policy: the mean over runs (line) and the 95th
    percentile (dotted), on a log axis (a reach that is zero or infinite is not drawn)."""
    labels = list(labels)
    colours = policy_colors(labels)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    for i in (labels.index(lab) for lab in policy_order(labels)):
        lab = labels[i]
        for values, style, name in ((reach_mean[i], policy_linestyle(lab), "mean"),
                                    (reach_p95[i], ":", "95 %")):
            y = np.where(np.isfinite(values) & (values > 0), values, np.nan)
            if np.isfinite(y).any():
                ax.plot(time, y, color=colours[lab], linestyle=style, label=f"{lab} ({name})")
    ax.set_yscale("log")
    style_axes(ax, "time [s]", "reach [m]", "Largest stealthy deviation\n(clairvoyant spoofer)")
    ax.legend(fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_frontier(frontier, labels, J: np.ndarray, reach_steady: np.ndarray) -> Figure:
    """The grid's policies (J_est, steady reach), the Pareto frontier (a line), the given
    policies (``labels``, their J and reach; the least-J one is the jamming-optimal) and
    the policy chosen at the reach limit (a star), reach on a log axis."""
    fig = new_figure(COLUMN_WIDTH, 2.8)
    ax = fig.add_subplot()
    r = np.asarray(frontier.reach_steady, float)
    shown = np.isfinite(r) & (r > 0)
    floor = float(np.min(r[shown])) / 10 if shown.any() else 1e-3
    clip = lambda v: np.where(np.asarray(v) > 0, v, floor)  # noqa: E731
    ax.plot(frontier.J, clip(r), "o", color="0.7", markersize=3, label="(p, q) grid")
    pts = np.asarray(frontier.pareto, int)
    ax.plot(np.asarray(frontier.J)[pts], clip(r[pts]), "-", color="k", linewidth=1,
            label="Pareto frontier")
    labels = list(labels)
    colours = policy_colors(labels)
    for i, lab in enumerate(labels):
        if np.isfinite(J[i]) and np.isfinite(reach_steady[i]):
            ax.plot(J[i], clip(reach_steady[i]), "s", color=colours[lab], markersize=5,
                    label=lab)
    if frontier.chosen >= 0:
        c = int(frontier.chosen)
        ax.plot(frontier.J[c], clip(r[c]), "*", color="C3", markersize=10,
                label=f"chosen (reach <= {frontier.reach_limit:g} m)")
        ax.axhline(frontier.reach_limit, color="C3", linewidth=0.8, linestyle=":")
    ax.set_yscale("log")
    style_axes(ax, f"{BOUND} J (jamming)", "steady reach [m] (spoofing)",
               "Jamming against spoofing")
    ax.legend(fontsize=FS_LEGEND, frameon=False)
    return fig


def stealth_figures(data) -> dict[str, Figure]:
    """{name: figure} of a :class:`~securetrack_cli.data.stealth.StealthData`."""
    figures = {"stealth_reach": fig_reach(data.time, data.policy, data.reach_mean,
                                          data.reach_p95)}
    if data.frontier is not None:
        figures["stealth_frontier"] = fig_frontier(data.frontier, data.policy, data.J,
                                                   data.reach_steady)
    return figures
