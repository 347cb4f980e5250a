"""The figures of a game file: per D, J of the leader policy over the jammer's choices
with its best response marked (:func:`fig_game_map`), and V_lead (with V_follow and the
i.i.d.-optimal policy against its best jammer) over the budget (:func:`fig_game_budget`);
:func:`game_figures` makes all."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..model.naming import PAPER_NAMES, Names
from .style import COLUMN_WIDTH, FS_LEGEND, cell_edges, finite_or_nan, new_figure, style_axes

_J = r"$J = \mathrm{tr}\,\bar{\Pi}$"

__all__ = ["game_figures", "fig_game_map", "fig_game_budget"]


def fig_game_map(alpha: np.ndarray, correlation: np.ndarray, j: np.ndarray,
                 best: tuple[float, float], wait: int, budget: float,
                 policy: tuple[float, float], words: Names = PAPER_NAMES) -> Figure:
    """J (n_alpha, n_correlation) of the leader policy over the jammer's (alpha,
    correlation) box, the best response marked; a curve over alpha when the family has
    one correlation."""
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    title = (f"J of the leader policy (p, q) = ({policy[0]:.3g}, {policy[1]:.3g})\n"
             f"over the jammer's choices, D = {wait}, budget {budget:g}")
    jj = finite_or_nan(np.asarray(j, float))
    if len(correlation) > 1:
        mesh = ax.pcolormesh(cell_edges(alpha), cell_edges(correlation), jj.T, shading="flat")
        fig.colorbar(mesh, ax=ax, label=words.with_unit(_J, words.j_unit()))
        ax.plot([best[0]], [best[1]], "r*", markersize=10, label="best response")
        style_axes(ax, "jam rate α [-]", "burst correlation c [-]", title)
        ax.legend(fontsize=FS_LEGEND, frameon=True, loc="lower left")
        return fig
    else:
        ax.plot(alpha, jj[:, 0], color="C0", label=_J)
        ax.plot([best[0]], [np.interp(best[0], alpha, jj[:, 0])], "r*", markersize=10,
                label="best response")
        style_axes(ax, "jam rate α [-]", words.with_unit(_J, words.j_unit()), title)
    ax.legend(fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_game_budget(budget: np.ndarray, wait: np.ndarray, v_lead: np.ndarray,
                    v_follow: np.ndarray, j_iid: np.ndarray,
                    words: Names = PAPER_NAMES) -> Figure:
    """V_lead (lines) and V_follow (markers) against the budget per D, with the
    i.i.d.-optimal policy against its best jammer (dotted; a log scale when it is far
    above)."""
    fig = new_figure(COLUMN_WIDTH, 2.9)
    ax = fig.add_subplot()
    for i, d in enumerate(wait):
        c = f"C{i % 10}"
        ax.plot(budget, finite_or_nan(v_lead[:, i]), "-s", color=c, markersize=3,
                label=f"D = {d}")
        ax.plot(budget, finite_or_nan(v_follow[:, i]), "o", color=c, markersize=5,
                fillstyle="none")
        ax.plot(budget, finite_or_nan(j_iid[:, i]), ":", color=c)
    values = np.concatenate([np.ravel(v_lead), np.ravel(j_iid)])
    values = values[np.isfinite(values) & (values > 0)]
    if values.size and values.max() > 20 * values.min():   # the i.i.d. policy far above
        ax.set_yscale("log")
    style_axes(ax, "jammer's budget [-]", words.with_unit(r"$J - \mathrm{cost}\,\alpha$",
                                                           words.j_unit()),
               "The game's value against the budget\n(lines: V_lead; circles: V_follow;\n"
               "dotted: the i.i.d.-optimal policy)")
    ax.legend(fontsize=FS_LEGEND, frameon=False)
    return fig


def game_figures(data, words: Names = PAPER_NAMES) -> dict[str, Figure]:
    """{name: Figure} of a :class:`~securetrack_cli.data.game.GameData`: one map per
    (budget, D) and, for a budget sweep, the values over the budget."""
    out: dict[str, Figure] = {}
    for b, budget in enumerate(data.budget):
        for i, d in enumerate(data.wait):
            name = f"game-map-D{int(d)}" + (f"-budget{budget:g}" if data.budget_sweep else "")
            out[name] = fig_game_map(data.map_alpha[b], data.map_correlation, data.map_J[b, i],
                                     (float(data.alpha_best[b, i]),
                                      float(data.correlation_best[b, i])),
                                     int(d), float(budget), tuple(data.policy[b, i]), words)
    out["game-budget"] = fig_game_budget(data.budget, data.wait, data.V_lead, data.V_follow,
                                         data.J_iid_policy, words)
    return out
