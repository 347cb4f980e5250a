"""The figures of a simulate file: paper Figs. 3-4 (trajectories), tracking error, realised
cost and the error covariance against the bound tr(Π̄) of eqs. (22)-(23)
(:func:`simulate_figures`), and the adaptive defence's figures (:func:`defence_figures`).

A policy is drawn in its colour of :func:`securetrack_cli.plots.style.policy_colors`, the
same in every figure.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

import mpl_toolkits.mplot3d  # noqa: F401  (registers the '3d' projection)

from ..data.simulate import PolicyRun, SimulateData
from ..model.naming import PAPER_NAMES, Names

from .style import (fit_legend, COLUMN_WIDTH, DOUBLE_WIDTH, FS_LABEL, FS_LEGEND, FS_TICK, FS_TITLE,
                    OPTIMAL_COLOR, REFERENCE_STYLE, as_vector, new_figure, policy_colors,
                    policy_linestyle, policy_order, style_axes, title_suffix)

__all__ = [
    "defence_figures",
    "fig_adaptive_estimate",
    "fig_adaptive_policy",
    "fig_cost_distribution",
    "fig_covariance",
    "fig_tracking_error",
    "fig_trajectories",
    "simulate_figures",
]


# --------------------------------------------------------------------------- figures
def fig_trajectories(time, reference, positions: Mapping[str, np.ndarray], alpha,
                     wait, names: Names = PAPER_NAMES, runs: int | None = None,
                     spoof_start: float | None = None) -> Figure:
    """Paper Figs. 3-4: reference circle (dashed black) and one run per policy (run 1 of
    ``runs``, said in the title when given; the spoof's start marked on each run with
    ``spoof_start`` [s]).

    Left a 3-D view (mpl_toolkits.mplot3d), right the top view of the first two
    reference states; each policy's line is labelled with the policy name and coloured by
    :func:`policy_colors`; axes named by ``names`` (the reference states and units).
    ``positions[label]`` is ``(steps+1, 3)``, or ``(steps+1, 2)`` for a planar reference
    (a generic plant's two reference states: the top view alone).
    """
    time = as_vector("time", time)
    reference = np.asarray(reference, dtype=float)
    k = reference.shape[1] if reference.ndim == 2 else 0
    if reference.shape != (time.size, k) or k not in (2, 3):
        raise ValueError(f"reference has shape {reference.shape}, expected {(time.size, 3)}")
    labels = policy_order(positions)
    colours = policy_colors(labels, names.sensors)

    fig = new_figure(DOUBLE_WIDTH if k == 3 else COLUMN_WIDTH, 3.4)
    if k == 3:
        fig.get_layout_engine().set(wspace=0.12)
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        ax2 = fig.add_subplot(1, 2, 2)
        ax3.plot(reference[:, 0], reference[:, 1], reference[:, 2], **REFERENCE_STYLE)
    else:
        ax3 = None
        ax2 = fig.add_subplot()
    ax2.plot(reference[:, 0], reference[:, 1], **REFERENCE_STYLE)
    for label in labels:
        pos = np.asarray(positions[label], dtype=float)
        if pos.shape != reference.shape:
            raise ValueError(f"positions[{label!r}] has shape {pos.shape}, "
                             f"expected {reference.shape}")
        style = dict(color=colours[label], linestyle=policy_linestyle(label),
                     linewidth=1.3 if label == "optimal" else 1.0, label=label)
        if ax3 is not None:
            ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], **style)
        ax2.plot(pos[:, 0], pos[:, 1], **style)
    if spoof_start is not None:
        k0 = min(int(np.searchsorted(time, spoof_start - 1e-9)), time.size - 1)
        for j, label in enumerate(labels):
            pos = np.asarray(positions[label], dtype=float)
            ax2.plot(pos[k0, 0], pos[k0, 1], "*", color=colours[label], markersize=8,
                     markeredgecolor="black", markeredgewidth=0.5,
                     label=f"spoof starts ({spoof_start:g} s)" if j == 0 else "_spoof")
    drawn = "" if runs is None else f" (run 1 of {runs})"
    if ax3 is None:
        ax2.set_aspect("equal", adjustable="datalim")
        style_axes(ax2, names.state_label(0), names.state_label(1))
        fig.suptitle(f"{names.title('trajectories')}{title_suffix(alpha, wait)}{drawn}",
                     fontsize=FS_TITLE + 1)
        same = _coincident_groups({k_: np.asarray(positions[k_], float) for k_ in labels},
                                  labels)
        long = max(len(x) for x in labels) > 16  # e.g. P=[[...]]: one entry per line
        fit_legend(fig, handles=_legend_lines(ax2.get_lines(), same), loc="outside lower center",
                   ncols=1 if long else min(len(labels) + 1, 4), fontsize=FS_LEGEND,
                   frameon=False)
        return fig
    ax3.set_xlabel(names.state_label(0), fontsize=FS_LABEL)
    ax3.set_ylabel(names.state_label(1), fontsize=FS_LABEL)
    ax3.set_zlabel(names.state_label(2), fontsize=FS_LABEL)
    ax3.tick_params(labelsize=FS_TICK)
    ax3.set_title("3-D view", fontsize=FS_TITLE)
    try:
        ax3.set_aspect("equalxy")
    except (NotImplementedError, ValueError):  # pragma: no cover - matplotlib < 3.6
        pass
    ax3.set_box_aspect(None, zoom=0.85)
    ax2.set_aspect("equal", adjustable="datalim")
    style_axes(ax2, names.state_label(0), names.state_label(1), names.view_title())
    fig.suptitle(f"{names.title('trajectories')}{title_suffix(alpha, wait)}{drawn}",
                 fontsize=FS_TITLE + 1)
    same = _coincident_groups({k: np.asarray(positions[k], float) for k in labels}, labels)
    fit_legend(fig, handles=_legend_lines(ax2.get_lines(), same), loc="outside lower center",
               ncols=min(len(labels) + 1, 6), fontsize=FS_LEGEND, frameon=False)
    return fig


#: The tracking error is drawn in full from this time on [s] (the table's RMS>10s).
SETTLING_TIME = 10.0


def fig_tracking_error(time, errors: Mapping[str, np.ndarray], alpha=None,
                       wait=None, names: Names = PAPER_NAMES,
                       settle: float = SETTLING_TIME,
                       spoof_start: float | None = None) -> Figure:
    """Tracking error over time (complements Figs. 3-4): mean and 5-95 % band per policy.

    ``errors[label]`` is ``(runs, steps+1)`` Euclidean position error (in the reference
    states' unit of ``names``). The mean from ``settle`` seconds on is the Line2D
    labelled with the policy, the band a fill (PolyCollection) with gid
    ``'band-<label>'``; before ``settle`` (the start from the initial state) the mean is
    drawn faintly (gid ``'start-<label>'``, no label) and the y axis is scaled to the
    settled part, so the steady difference between policies shows. ``spoof_start`` [s]:
    the spoof's start, a labelled vertical line.
    """
    from .integrity import mark_spoof

    time = as_vector("time", time)
    labels = policy_order(errors)
    colours = policy_colors(labels, names.sensors)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    runs = set()
    top = 0.0
    for label in labels:
        e = np.asarray(errors[label], dtype=float)
        if e.ndim == 1:
            e = e[None, :]
        if e.shape[1] != time.size:
            raise ValueError(f"errors[{label!r}] has {e.shape[1]} steps, expected {time.size}")
        runs.add(e.shape[0])
        lo, hi = np.percentile(e, [5, 95], axis=0)
        mean = e.mean(axis=0)
        on = time >= (settle if time[-1] > settle else time[0])
        start = ~on
        start[np.argmax(on)] = True  # the faint start meets the settled line
        band = ax.fill_between(time[on], lo[on], hi[on], color=colours[label], alpha=0.2,
                               linewidth=0)
        band.set_gid(f"band-{label}")
        top = max(top, float(np.nanmax(hi[on])) if np.any(np.isfinite(hi[on])) else 0.0)
        if np.count_nonzero(start) > 1:
            faint, = ax.plot(time[start], mean[start], color=colours[label], alpha=0.3,
                             linewidth=0.8, label="_start")
            faint.set_gid(f"start-{label}")
        # optimal wider, under the others' dashes: it shows even where the means coincide
        ax.plot(time[on], mean[on], color=colours[label], linestyle=policy_linestyle(label),
                linewidth=2.0 if label == "optimal" else 1.1, label=label)
    nruns = f" over {runs.pop()} runs" if len(runs) == 1 else ""
    if time[-1] > settle:
        legend = f"(mean, 5–95 %{nruns}; faint: t < {settle:g} s)"
    else:
        legend = f"(line: mean, band: 5–95 %{nruns})"
    mark_spoof(ax, spoof_start)
    style_axes(ax, "time [s]", names.with_unit("position error", names.position_unit()),
           f"Tracking error{title_suffix(alpha, wait)}\n{legend}")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(0, 1.1 * top if top > 0 else None)
    same = _coincident_groups({k: np.asarray(errors[k], float) for k in labels}, labels)
    drawn = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")
             and ln.get_label() in same]
    spoof = [ln for ln in ax.get_lines() if ln.get_label().startswith("spoof starts")]
    fit_legend(fig, handles=_legend_lines(drawn, same) + spoof, loc="outside lower center",
               ncols=min(len(labels), 3), fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_cost_distribution(costs: Mapping[str, np.ndarray], alpha=None, wait=None,
                          names: Names = PAPER_NAMES) -> Figure:
    """Distribution of the realised cost over runs: one box per policy.

    Box = quartiles, line = median, whiskers = 5-95 %; non-finite costs are left out
    and counted in the tick label.
    """
    labels = policy_order(costs)
    colours = policy_colors(labels, names.sensors)
    data, ticks = [], []
    for label in labels:
        c = np.asarray(costs[label], dtype=float).ravel()
        bad = int((~np.isfinite(c)).sum())
        data.append(c[np.isfinite(c)])
        ticks.append(label + (f"\n({bad} diverged)" if bad else ""))
    fig = new_figure(COLUMN_WIDTH, 2.6)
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
    style_axes(ax, "policy", "cost [-]" if names.paper else "cost (Q- and R-weighted sum)",
           f"Realised cost{title_suffix(alpha, wait)}\n(box: quartiles, whiskers: 5–95 %"
           + (f" of {np.size(costs[labels[0]])} runs)"
              if len({np.size(costs[k]) for k in labels}) == 1 else ")"))
    return fig


def _legend_lines(lines, groups: Mapping[str, tuple[int, int, str]]) -> list[Line2D]:
    """Legend proxies of ``lines``; a line whose data equal an earlier one's is listed as
    '<label> (= <first>)', so a reader knows why it lies on top of it."""
    out = []
    for ln in lines:
        label = ln.get_label()
        k, _n, first = groups.get(label, (0, 1, label))
        if label.startswith("_"):
            continue
        out.append(Line2D([], [], color=ln.get_color(), linestyle=ln.get_linestyle(),
                          linewidth=ln.get_linewidth(), marker=ln.get_marker(),
                          markersize=ln.get_markersize(),
                          markeredgecolor=ln.get_markeredgecolor(),
                          markeredgewidth=ln.get_markeredgewidth(),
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
                   alpha=None, wait=None, names: Names = PAPER_NAMES) -> Figure:
    """Mean tr(Π_k) over runs against the bound J = tr(Π̄) of eqs. (22)-(23).

    Per policy: the mean is the solid Line2D labelled ``label``; its bound is a
    horizontal dashed line of the same colour labelled ``'<label> bound'`` (omitted if
    +inf/NaN), drawn over the means with a white halo (a policy whose mean sits on its
    bound, e.g. camera-only, still shows both). Policies with identical means (e.g.
    'optimal' and 'gps' at p* = 0, q* = 1) are drawn widest first, so each shows as a
    band around the next; equal bounds alternate their dashes.
    """
    time = as_vector("time", time)
    labels = policy_order(trace_cov)
    colours = policy_colors(labels, names.sensors)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    means, counts = {}, set()
    for label in labels:
        t = np.asarray(trace_cov[label], dtype=float)
        if t.ndim == 1:
            t = t[None, :]
        counts.add(t.shape[0])
        if t.shape[1] != time.size:
            raise ValueError(f"trace_cov[{label!r}] has {t.shape[1]} steps, expected {time.size}")
        means[label] = t.mean(axis=0)
    nruns = f"{counts.pop()} " if len(counts) == 1 else ""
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
    # a log axis: the start from X0 (often 10-100 times the steady value) and the bounds
    # both readable; axhline does not autoscale: every bound kept inside the axes
    values = np.concatenate([m[np.isfinite(m) & (m > 0)] for m in means.values()]
                            + [np.array(list(finite.values()), float)])
    values = values[values > 0]
    if values.size:
        ax.set_yscale("log")
        ax.set_ylim(values.min() / 1.25, values.max() * 1.25)
    style_axes(ax, "time [s]", names.with_unit(r"mean tr($\Pi_k$)", names.j_unit()),
           f"Estimation error covariance{title_suffix(alpha, wait)}\n"
           f"(solid: mean over {nruns}runs, " + r"dashed: bound tr$\,\bar{\Pi}$)")
    ax.set_xlim(time[0], time[-1])
    legend.append(Line2D([], [], color="black", label="bound (same colour)",
                         **{k: v for k, v in _bound_style(0, 1).items() if k != "zorder"}))
    fit_legend(fig, handles=legend, loc="outside lower center", ncols=2,
               fontsize=FS_LEGEND, frameon=False)
    return fig

# --------------------------------------------------------------------------- bundle
def simulate_figures(time, reference, policies: Mapping[str, PolicyRun],
                     alpha, wait, names: Names = PAPER_NAMES, settle: float = SETTLING_TIME,
                     spoof_start: float | None = None) -> dict[str, Figure]:
    """All figures of a simulation: ``'trajectories'`` (Figs. 3-4, first run of each
    policy), ``'tracking-error'`` (steady from ``settle`` [s] on), ``'cost'`` and
    ``'covariance'``; a spoof's start (``spoof_start`` [s]) marked on the first two.

    ``policies[label]``: a :class:`~securetrack_cli.data.simulate.PolicyRun` (its
    ``position`` (runs, steps+1, n_ref), ``error`` and ``trace_cov`` (runs, steps+1),
    ``cost`` (runs,), ``J_bound``).
    """
    positions, runs = {}, set()
    for label, d in policies.items():
        pos = np.asarray(d.position, dtype=float)
        positions[label] = pos[0] if pos.ndim == 3 else pos
        runs.add(pos.shape[0] if pos.ndim == 3 else 1)
    return {
        "trajectories": fig_trajectories(time, reference, positions, alpha, wait, names,
                                         runs=max(runs), spoof_start=spoof_start),
        "tracking-error": fig_tracking_error(
            time, {k: d.error for k, d in policies.items()}, alpha, wait, names, settle,
            spoof_start),
        "cost": fig_cost_distribution({k: d.cost for k, d in policies.items()}, alpha, wait,
                                      names),
        "covariance": fig_covariance(
            time, {k: d.trace_cov for k, d in policies.items()},
            {k: float(d.J_bound) for k, d in policies.items()}, alpha, wait, names),
    }

# --------------------------------------------------------------------------- adaptive defence
def fig_adaptive_estimate(time, alpha_true, alpha_hat) -> Figure:
    """The adaptive policy's estimate alpha_hat (mean and 5-95 % band over runs) against
    the true alpha_k. ``time`` (steps,) [s]; ``alpha_true`` (steps,); ``alpha_hat``
    (runs, steps). Band gid ``'band-alpha_hat'``; lines labelled."""
    time = as_vector("time", time)
    alpha_true = as_vector("alpha_true", alpha_true, time.size)
    ah = np.asarray(alpha_hat, dtype=float)
    if ah.ndim != 2 or ah.shape[1] != time.size:
        raise ValueError(f"alpha_hat has shape {ah.shape}, expected (runs, {time.size})")
    fig = new_figure(COLUMN_WIDTH, 2.4)
    ax = fig.add_subplot()
    lo, hi = np.percentile(ah, [5, 95], axis=0)
    band = ax.fill_between(time, lo, hi, color=OPTIMAL_COLOR, alpha=0.25, linewidth=0)
    band.set_gid("band-alpha_hat")
    from matplotlib import patheffects

    ax.plot(time, ah.mean(axis=0), color=OPTIMAL_COLOR, linewidth=1.2, label="α̂ (mean)",
            zorder=2)
    # the true alpha over the mean, dashed with a white halo: it shows where they coincide
    ax.plot(time, alpha_true, color="black", linestyle=(0, (4, 3)), linewidth=1.2,
            label="true α", zorder=3,
            path_effects=[patheffects.withStroke(linewidth=2.6, foreground="white")])
    style_axes(ax, "time [s]", "attack probability",
           f"In-flight estimate of α\n(line: mean, band: 5–95 % over {ah.shape[0]} runs)")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(-0.02, 1.02)
    fit_legend(fig, handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_adaptive_policy(time, policy, names: Names = PAPER_NAMES) -> Figure:
    """The adaptive policy over time: mean p_k and q_k over runs with 5-95 % bands.
    ``policy`` (runs, steps, 2). Lines with gid ``'p'`` and ``'q'``."""
    time = as_vector("time", time)
    pol = np.asarray(policy, dtype=float)
    if pol.ndim != 3 or pol.shape[1:] != (time.size, 2):
        raise ValueError(f"policy has shape {pol.shape}, expected (runs, {time.size}, 2)")
    fig = new_figure(COLUMN_WIDTH, 2.4)
    ax = fig.add_subplot()
    for k, (name, colour, text) in enumerate((("p", "#d62728", names.p_label()),
                                              ("q", OPTIMAL_COLOR, names.q_label()))):
        lo, hi = np.percentile(pol[..., k], [5, 95], axis=0)
        band = ax.fill_between(time, lo, hi, color=colour, alpha=0.2, linewidth=0)
        band.set_gid(f"band-{name}")
        line, = ax.plot(time, pol[..., k].mean(axis=0), color=colour, linewidth=1.2, label=text)
        line.set_gid(name)
    style_axes(ax, "time [s]", "switching probability",
           f"Adaptive policy over time\n(line: mean, band: 5–95 % over {pol.shape[0]} runs)")
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(-0.02, 1.02)
    fit_legend(fig, handles=ax.get_lines(), loc="outside lower center", ncols=2,
               fontsize=FS_LEGEND, frameon=False)
    return fig


def defence_figures(data: SimulateData, names: Names = PAPER_NAMES) -> dict[str, Figure]:
    """A simulation's defence figures: per adaptive policy ``'<label>-alpha-hat'`` and
    ``'<label>-policy'`` (the chain's steps of ``data.time``; the estimate against the true
    alpha_k of a time-varying attacker, else against the constant ``data.alpha``)."""
    time = as_vector("time", data.time)
    figs = {}
    for label, run in data.policies.items():
        if run.adaptive is None:
            continue
        ah = np.asarray(run.adaptive.alpha_hat, dtype=float)
        t = time[:ah.shape[1]]
        at = np.full(t.size, data.alpha) if data.alpha_true is None else data.alpha_true
        figs[f"{label}-alpha-hat"] = fig_adaptive_estimate(t, at, ah)
        figs[f"{label}-policy"] = fig_adaptive_policy(t, run.adaptive.policy, names)
    return figs
