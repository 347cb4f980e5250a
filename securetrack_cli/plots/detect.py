"""The figures of a detect file (and of the Monte Carlo figures it is checked against):
P(detect by t) per policy with the Monte Carlo share of runs on top
(:func:`fig_detect_probability`), the spoof's deviation with the alarm times
(:func:`fig_deviation`) and the ROC (:func:`fig_roc`); :func:`detect_figures` makes all.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from .style import (fit_legend, COLUMN_WIDTH, FS_LEGEND, new_figure, policy_colors, policy_linestyle,
                    policy_order, style_axes)

__all__ = ["detect_figures", "fig_detect_probability", "fig_deviation", "fig_roc",
           "monte_carlo_share", "untested"]


def untested(labels: Sequence[str], p_detect: np.ndarray) -> list[str]:
    """The policies whose P(detect) is NaN: they fly no tested sensor after the start."""
    return [lab for i, lab in enumerate(labels) if not np.any(np.isfinite(p_detect[i]))]


def _legend(ax, missing: Sequence[str]) -> None:
    """The legend of ``ax``, titled with the policies not tested (drawn nowhere)."""
    title = f"not tested: {', '.join(missing)}" if missing else None
    if ax.get_legend_handles_labels()[0]:
        fit_legend(ax, fontsize=FS_LEGEND, frameon=False, title=title, title_fontsize=FS_LEGEND)
    elif title:
        ax.text(0.5, 0.5, title, transform=ax.transAxes, ha="center", va="center",
                fontsize=FS_LEGEND)


def monte_carlo_share(time: np.ndarray, start: float, detection_time: np.ndarray) -> np.ndarray:
    """The share of runs whose first alarm at or after ``start`` came by each t of ``time``
    (detection_time (runs,) [s after start], NaN: none)."""
    det = np.asarray(detection_time, float)
    hit = np.where(np.isfinite(det), start + det, np.inf)
    return (hit[None, :] <= np.asarray(time, float)[:, None] + 1e-9).mean(axis=1)


def fig_detect_probability(time, labels: Sequence[str], p_detect: np.ndarray, start: float,
                           share: Mapping[str, np.ndarray] | None = None,
                           sensors: Sequence[str] = ("gps", "camera")) -> Figure:
    """P(detect by t) (lines, exact) per policy, and the Monte Carlo share of runs with a
    detection by t (markers, ``share[label]`` on ``time``) where given; the policies not
    tested (NaN) are named in the legend's title."""
    labels = list(labels)
    colours = policy_colors(labels, sensors)  # the simulate figures' colours
    missing = untested(labels, p_detect)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    for i in (labels.index(lab) for lab in policy_order(labels)):
        lab = labels[i]
        if lab in missing:
            continue
        ax.plot(time, p_detect[i], color=colours[lab], linestyle=policy_linestyle(lab),
                label=f"{lab} (exact)")
        if share is not None and lab in share:
            every = max(1, len(time) // 30)
            ax.plot(time[::every], share[lab][::every], "o", color=colours[lab], markersize=3,
                    label=f"{lab} (Monte Carlo)")
    ax.axvline(start, color="grey", linewidth=0.8, linestyle=":",
               label=f"spoof starts ({start:g} s)")
    style_axes(ax, "time [s]", "P(alarm by t)", "Detection of the spoof\n(an alarm at or after its start)")
    ax.set_ylim(-0.02, 1.02)
    _legend(ax, missing)
    return fig


def fig_deviation(time, labels: Sequence[str], deviation: np.ndarray, start: float,
                  alarms: Mapping[str, np.ndarray] | None = None,
                  p_detect: np.ndarray | None = None, unit: str = "m",
                  sensors: Sequence[str] = ("gps", "camera")) -> Figure:
    """The noise-free position deviation the spoof causes per policy without a reaction
    to the alarms (in ``unit``), with the median
    first-alarm time (where P(detect by t) crosses 1/2: a dashed line) and the Monte Carlo
    runs' alarm times (ticks at the bottom, ``alarms[label]`` in seconds after start)."""
    labels = list(labels)
    colours = policy_colors(labels, sensors)  # the simulate figures' colours
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    top = float(np.nanmax(deviation)) if np.size(deviation) else 1.0
    for i in (labels.index(lab) for lab in policy_order(labels)):
        lab = labels[i]
        ax.plot(time, deviation[i], color=colours[lab], linestyle=policy_linestyle(lab),
                label=lab)
        if p_detect is not None and np.any(p_detect[i] >= 0.5):
            ax.axvline(time[int(np.argmax(p_detect[i] >= 0.5))], color=colours[lab],
                       linestyle="--", linewidth=0.8)
        if alarms is not None and lab in alarms:
            t = start + np.asarray(alarms[lab], float)
            t = t[np.isfinite(t)]
            ax.plot(t, np.full(t.size, -0.03 * max(top, 1e-9)), "|", color=colours[lab],
                    markersize=6)
    ax.axvline(start, color="grey", linewidth=0.8, linestyle=":",
               label=f"spoof starts ({start:g} s)")
    style_axes(ax, "time [s]", f"deviation [{unit}]" if unit else "deviation",
               "Deviation caused by the spoof, no reaction\n"
               "(dashed: median alarm; ticks: MC alarms)")
    fit_legend(ax, fontsize=FS_LEGEND, frameon=False)
    return fig


def fig_roc(labels: Sequence[str], false_alarm: np.ndarray, p_detect: np.ndarray,
            roc_time: float, start: float,
            sensors: Sequence[str] = ("gps", "camera")) -> Figure:
    """The ROC: in-control alarms per tested step against P(detect by roc_time), over
    the range of detector thresholds, per policy; the policies not tested (NaN) are named
    in the legend's title."""
    labels = list(labels)
    colours = policy_colors(labels, sensors)  # the simulate figures' colours
    missing = untested(labels, p_detect)
    fig = new_figure(COLUMN_WIDTH, 2.6)
    ax = fig.add_subplot()
    for i in (labels.index(lab) for lab in policy_order(labels)):
        lab = labels[i]
        if lab in missing:
            continue
        ax.plot(false_alarm, p_detect[i], marker="o", markersize=3, color=colours[lab],
                linestyle=policy_linestyle(lab), label=lab)
    ax.set_xscale("log")
    style_axes(ax, "false alarms per tested step", f"P(alarm by {roc_time - start:g} s after start)",
           "ROC over the detector's threshold")
    ax.set_ylim(-0.02, 1.02)
    _legend(ax, missing)
    return fig


def detect_figures(data, simulate=None, unit: str = "m",
                   sensors: Sequence[str] = ("gps", "camera")) -> dict[str, Figure]:
    """{name: Figure} of a :class:`~securetrack_cli.data.detect.DetectData`; ``simulate``:
    the :class:`~securetrack_cli.data.simulate.SimulateData` of a simulate run of the same
    scenario (its Monte Carlo share and alarm times are drawn on top), or None; ``unit``
    the deviation's, ``sensors`` the scenario's S1 and S2 (their policies' colours)."""
    start = float(data.attrs.get("start", 0.0))
    share = alarms = None
    if simulate is not None:
        found = {lab: run.detection for lab, run in simulate.policies.items()
                 if run.detection is not None and lab in data.policy}
        share = {lab: monte_carlo_share(data.time, start, d.detection_time)
                 for lab, d in found.items()}
        alarms = {lab: d.detection_time for lab, d in found.items()}
    return {
        "detect_probability": fig_detect_probability(data.time, data.policy, data.p_detect,
                                                     start, share, sensors),
        "detect_deviation": fig_deviation(data.time, data.policy, data.deviation, start,
                                          alarms, data.p_detect, unit, sensors),
        "detect_roc": fig_roc(data.policy, data.roc["false_alarm"], data.roc["p_detect"],
                              float(data.attrs.get("roc_time", start)), start, sensors),
    }
