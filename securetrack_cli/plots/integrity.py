"""The figure of a detector flown in a simulate file (:func:`fig_detector`): one run's
statistic g_k = r_T' S_TT^-1 r_T of the tested rows against the alarm threshold, with the
spoof's start, the alarms and the periods flown on the other sensor after an alarm
(``on_alarm: switch``) marked; :func:`integrity_figures` makes one per policy that flies a
tested sensor.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from ..data.simulate import SimulateData
from ..model.naming import PAPER_NAMES, Names
from .style import (fit_legend, COLUMN_WIDTH, FS_LEGEND, new_figure, policy_colors, style_axes,
                    title_suffix)

__all__ = ["fig_detector", "integrity_figures", "mark_spoof", "switch_periods"]

#: Colours of the marks: the spoof's start, the alarms, the switch periods, the threshold.
SPOOF_COLOR, ALARM_COLOR, SWITCH_COLOR, THRESHOLD_COLOR = "#6a3d9a", "#e31a1c", "#b2df8a", "black"


def switch_periods(time: np.ndarray, alarm: np.ndarray, hold: float) -> list[tuple[float, float]]:
    """The periods [t_alarm, t_alarm + hold) flown on the other sensor after each alarm of
    one run (``alarm`` (steps,) on ``time`` (steps,) [s]), overlapping ones merged."""
    spans: list[tuple[float, float]] = []
    for t in np.asarray(time, float)[np.asarray(alarm, bool)]:
        if spans and t <= spans[-1][1]:
            spans[-1] = (spans[-1][0], max(spans[-1][1], t + hold))
        else:
            spans.append((float(t), float(t + hold)))
    return spans


def mark_spoof(ax, start: float | None) -> None:
    """The spoof's start as a labelled vertical line on ``ax`` (nothing for None)."""
    if start is not None:
        ax.axvline(start, color=SPOOF_COLOR, linestyle=":", linewidth=1.2,
                   label=f"spoof starts ({start:g} s)")


def fig_detector(time, statistic, alarm, thresholds: Mapping[str, float], label: str,
                 run: int, runs: int, spoof_start: float | None = None,
                 hold: float | None = None, colour: str = "#1f77b4", alpha=None,
                 wait=None, note: str = "") -> Figure:
    """One run's detector statistic (``statistic`` (steps,), NaN where no tested sensor
    measured; ``alarm`` (steps,)) on ``time`` (steps,) [s], on a log axis, with the
    thresholds {legend label: value} as horizontal lines, the alarms as markers, the spoof's
    start and, with ``hold`` [s], the switch periods shaded; the title names the policy and
    the run drawn (``run`` of ``runs``, 1-based) and ``note`` (e.g. where the alarm rule is
    not a threshold on g_k)."""
    time = np.asarray(time, float)
    g = np.asarray(statistic, float)
    hit = np.asarray(alarm, bool)
    fig = new_figure(COLUMN_WIDTH, 2.8)
    ax = fig.add_subplot()
    if hold is not None:
        for k, (t0, t1) in enumerate(switch_periods(time, hit, hold)):
            ax.axvspan(t0, min(t1, time[-1]), color=SWITCH_COLOR, alpha=0.5, linewidth=0,
                       label=f"on the other sensor ({hold:g} s after an alarm)" if k == 0
                       else "_switch")
    shown = np.where(g > 0, g, np.nan)
    ax.plot(time, shown, color=colour, linewidth=0.8, label="statistic g_k")
    for k, (name, value) in enumerate(thresholds.items()):
        ax.axhline(value, color=THRESHOLD_COLOR, linestyle=("--", "-.", ":")[k % 3],
                   linewidth=1.0, label=name)
    if hit.any():
        ax.plot(time[hit], np.where(np.isfinite(shown[hit]), shown[hit],
                                    max(thresholds.values(), default=1.0)),
                "v", color=ALARM_COLOR, markersize=4, linestyle="none",
                label=f"alarms ({int(hit.sum())})")
    mark_spoof(ax, spoof_start)
    ax.set_yscale("log")
    style_axes(ax, "time [s]", "detector statistic",
               f"Detector, {label}{title_suffix(alpha, wait)}\n(run {run} of {runs}"
               + (f"; {note})" if note else ")"))
    ax.set_xlim(time[0], time[-1])
    fit_legend(fig, handles=[h for h in ax.get_legend_handles_labels()[0]],
               loc="outside lower center", ncols=2, fontsize=FS_LEGEND, frameon=False)
    return fig


def integrity_figures(data: SimulateData, thresholds: Mapping[str, float],
                      spoof_start: float | None, hold: float | None,
                      names: Names = PAPER_NAMES, note: str = "") -> dict[str, Figure]:
    """``'<label>-detector'`` per policy of ``data`` with a detector that flew a tested
    sensor (run 1 drawn); ``note`` as :func:`fig_detector`'s."""
    figs = {}
    colours = policy_colors(list(data.policies), names.sensors)
    for label, run in data.policies.items():
        det = run.detection
        if det is None or not np.isfinite(np.asarray(det.statistic)).any():
            continue
        figs[f"{label}-detector"] = fig_detector(
            np.asarray(data.time)[:-1], det.statistic[0], det.alarm[0], thresholds, label,
            1, data.runs, spoof_start, hold, colours[label], data.alpha, data.wait, note)
    return figs
