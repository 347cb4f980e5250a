"""The steady window of a Monte Carlo: the mean of tr(Pi_k) over the runs and the steps from
``settle`` seconds to the end, its standard error over runs, and whether the filter had
settled there (:func:`steady_trace`).

A run set has *not settled* when the window's mean still moves: either the per-run slope of
tr(Pi_k) over the window (least squares on time) or the per-run difference between the
window's first and second half is, averaged over the runs, more than
:data:`SETTLE_Z` standard errors (over the runs, which are independent) from 0 and more
than :data:`SETTLE_REL` of the window's mean in size (the change over the window, for the
slope). Its mean then lies above the steady-state value and the bound J_est of eq. (22)
is not what it should be compared with.
"""
from __future__ import annotations

import math

import numpy as np

#: How many standard errors a drift must exceed to count.
SETTLE_Z = 3.0
#: How large, relative to the window's mean, a drift must be to count (a significant drift
#: of a part in a thousand does not move any printed figure).
SETTLE_REL = 1e-3


def steady_trace(time: np.ndarray, trace_cov: np.ndarray, settle: float) -> dict:
    """The steady figures of tr(Pi_k), trace_cov (runs, steps+1) on time (steps+1,) [s],
    over the steps with time >= settle [s]. Returns ``mean`` (over runs and those steps),
    ``se`` (its standard error over runs; NaN for one run), ``settled`` (True, False, or
    None where it cannot be told: one run, fewer than 4 steps in the window), ``drift``
    (second-half mean minus first-half mean, averaged over runs) and ``window`` (its first
    and last time [s]); every figure NaN (settled None) when no step is in the window."""
    time = np.asarray(time, float)
    trace_cov = np.asarray(trace_cov, float)
    on = time >= settle - 1e-9
    runs = trace_cov.shape[0]
    nan = float("nan")
    if not on.any():
        return dict(mean=nan, se=nan, settled=None, drift=nan, window=(nan, nan))
    t = time[on]
    x = trace_cov[:, on]
    per_run = x.mean(axis=1)
    mean = float(per_run.mean())
    se = float(np.std(per_run, ddof=1) / math.sqrt(runs)) if runs > 1 else nan
    n = t.size
    half = n // 2
    drift = float(np.mean(x[:, n - half:].mean(axis=1) - x[:, :half].mean(axis=1))) \
        if half else nan
    settled = None
    if runs > 1 and n >= 4 and np.all(np.isfinite(x)):
        diff = x[:, n - half:].mean(axis=1) - x[:, :half].mean(axis=1)
        tc = t - t.mean()
        slope = (x - x.mean(axis=1, keepdims=True)) @ tc / float(tc @ tc)
        span = float(t[-1] - t[0])
        floor = SETTLE_REL * abs(mean)
        moving = any(abs(v.mean()) > SETTLE_Z * np.std(v, ddof=1) / math.sqrt(runs)
                     and abs(v.mean()) * scale > floor
                     for v, scale in ((diff, 1.0), (slope, span)))
        settled = not moving
    return dict(mean=mean, se=se, settled=settled, drift=drift,
                window=(float(t[0]), float(t[-1])))
