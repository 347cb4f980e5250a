"""Detection figures of the residual detectors (:mod:`spoof`): per-run figures of a
Monte Carlo (:func:`run_figures`), the detectors' in-control average run lengths
(:func:`chi2_arl0`, :func:`cusum_arl0` by Brook and Evans' Markov chain, Biometrika 1972,
and :func:`siegmund_arl`, Siegmund's approximation), and the chi2 detector's noncentrality
and first-alarm probability along a mode path (:func:`first_alarm_probability`).
"""
from __future__ import annotations

import math

import numpy as np


def run_figures(time: np.ndarray, error: np.ndarray, statistic: np.ndarray,
                alarm: np.ndarray, start: int | None) -> dict:
    """Per-run figures of one policy's runs. time (steps+1,) [s]; error (runs, steps+1)
    the position error; statistic, alarm (runs, steps); start: the spoof's first step
    (None: no spoof). Returns detection_time (runs,) [s from start to the first alarm at
    or after it, NaN if none], deviation_at_detection (runs,) [error then], max_deviation
    (runs,) [largest error from start to the end] (all NaN without a spoof) and
    false_alarm_rate (alarms per tested step before start; all steps without a spoof)."""
    runs, steps = alarm.shape
    first = steps if start is None else int(start)
    tested = np.isfinite(statistic[:, :first])
    n_tested = int(tested.sum())
    rate = float(alarm[:, :first][tested].sum() / n_tested) if n_tested else math.nan
    nan = np.full(runs, np.nan)
    if start is None or first >= steps:
        return dict(detection_time=nan, deviation_at_detection=nan.copy(),
                    max_deviation=nan.copy(), false_alarm_rate=rate)
    late = alarm[:, first:]
    hit = late.any(axis=1)
    k = first + np.argmax(late, axis=1)
    det_time = np.where(hit, time[np.minimum(k, steps)] - time[first], np.nan)
    dev = np.where(hit, error[np.arange(runs), np.minimum(k, steps)], np.nan)
    return dict(detection_time=det_time, deviation_at_detection=dev,
                max_deviation=np.max(error[:, first:], axis=1), false_alarm_rate=rate)


def chi2_arl0(level: float) -> float:
    """The chi2 detector's mean tested steps to a false alarm: 1 / level (a geometric
    run length: independent innovations, each alarming with probability level)."""
    return 1.0 / float(level)


def one_sided_arl(drift: float, threshold: float, shift: float = 0.0,
                  states: int = 401) -> float:
    """Brook and Evans' ARL of the one-sided CUSUM C = max(0, C + z - k) > h on
    z ~ N(shift, 1): the interval [0, h) cut into ``states`` - 1 cells of width
    w = h / (states - 1/2) plus the state 0 (the midpoints i w), transition
    probabilities of the N(shift, 1) increments between the cells, ARL = e_0' (I - Q)^-1 1."""
    from scipy import stats

    k, h = float(drift), float(threshold)
    m = int(states)
    w = 2.0 * h / (2 * m - 1)
    mid = np.arange(m) * w
    upper = mid[None, :] + w / 2.0 - mid[:, None] + k - shift   # z below this lands in j
    lower = mid[None, :] - w / 2.0 - mid[:, None] + k - shift
    q = stats.norm.cdf(upper) - stats.norm.cdf(lower)
    q[:, 0] = stats.norm.cdf(w / 2.0 - mid + k - shift)         # to 0 (C + z - k < w/2)
    arl = np.linalg.solve(np.eye(m) - q, np.ones(m))
    return float(arl[0])


def cusum_arl0(drift: float, threshold: float, rows: int = 1, states: int = 401) -> float:
    """The cusum detector's in-control mean tested steps to a false alarm on ``rows``
    whitened rows (two sums each): 1 / ARL0 = 2 rows / ARL+ (Brook-Evans' one-sided ARL+;
    the two-sided combination of Montgomery, Introduction to Statistical Quality Control,
    Sec. 9.1, exact for the one-row two-sided chart up to its Markov-chain cells)."""
    return one_sided_arl(drift, threshold, 0.0, states) / (2.0 * int(rows))


def siegmund_arl(drift: float, threshold: float, shift: float = 0.0,
                 two_sided: bool = True) -> float:
    """Siegmund's approximation of the CUSUM's ARL: with Delta = shift - k and
    b = h + 1.166, ARL+ = (exp(-2 Delta b) + 2 Delta b - 1) / (2 Delta^2) (b^2 if Delta =
    0); two-sided in control 1 / ARL = 2 / ARL+."""
    delta = float(shift) - float(drift)
    b = float(threshold) + 1.166
    one = b * b if delta == 0 else (math.exp(-2 * delta * b) + 2 * delta * b - 1) / (2 * delta ** 2)
    return one / 2.0 if two_sided else one
