"""The clairvoyant stealthy reach: the largest position deviation a spoofer causes along a
mode path while every step's innovation shift stays below a noncentrality (Mo and
Sinopoli's stealthy attack, on a Markov-switching sensor schedule).

Along a mode path the closed loop (the tracker of eq. 15 on x^, the Kalman filter of eqs.
17-19, the linear plant of eq. 1) is linear in the spoof. With xi_k = (dx_k, dx^_k) the
deviation of the state and of the prediction from the same run unspoofed, v_k the shift of
the innovation on the attacked rows A_k (the spoofer's free choice: its offset is v_k minus
C_A (dx_k - dx^_k)) and N_k the step's other rows (their shift C_N (dx_k - dx^_k) is forced:
a secure reading pulls the estimate back),

    xi_{k+1} = Phi_k xi_k + [0; A L_A] v_k,
    Phi_k = [[A, -B K], [A L_N C_N, A - A L_N C_N - B K]],   L = Pi C' S^-1 (eq. 19's S),

so the position deviation at step T is sum_k M_{T,k} v_k. A stealthy spoofer keeps
v_k' S_AA^-1 v_k <= lam_k (the Schur complement: never more than the noncentrality of the
whole tested shift), lam_k = :func:`noncentrality` of the step's tested rows. Its largest
deviation in a unit direction w of the reference states is
sqrt(lam_k)-weighted sum_k ||U_k' M_{T,k}' w|| (S_AA = U U'), maximised over w here
(:func:`largest_sum_of_norms`). An attacked row the detector does not test that reaches the
estimate makes the reach infinite from its step on.

Pure numerics: the rows of each mode (:func:`attacked_rows`), the per-step terms of a batch
of runs (:func:`path_terms`) and the reach at chosen steps (:func:`reach_at`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Directions tried before the ascent of :func:`largest_sum_of_norms` (per half-circle or
#: hemisphere) and its iterations.
DIRECTIONS = 48
ASCENT_STEPS = 40


def noncentrality(level: float, false_alarm: float, b: int) -> float:
    """lam: the noncentrality at which the chi2 test of b rows at ``false_alarm``
    (threshold chi2.isf(false_alarm, b)) alarms with probability ``level`` (> false_alarm):
    ncx2.sf(tau, b, lam) = level. 0 for b = 0."""
    from scipy import optimize, stats

    if b == 0:
        return 0.0
    if not false_alarm < level < 1:
        raise ValueError(f"level {level} must be in (false_alarm = {false_alarm}, 1)")
    tau = stats.chi2.isf(false_alarm, b)
    f = lambda lam: stats.ncx2.sf(tau, b, lam) - level  # noqa: E731
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-12, rtol=1e-12))


@dataclass(frozen=True, eq=False)
class ModeRows:
    """One mode's measurement as the spoofer sees it: C (b, n), R (b, b); ``slot`` (b,):
    the index of each attacked row among the spoofed rows (-1: not attacked); ``tested``
    (b,) bool; ``lam``: the noncentrality allowed at this mode's tested rows."""

    c: np.ndarray
    r: np.ndarray
    slot: np.ndarray
    tested: np.ndarray
    lam: float


def attacked_rows(system, layout, sensor: int, rows: np.ndarray, tested_sensors,
                  level: float, false_alarm: float) -> dict[int, ModeRows]:
    """Every measuring mode's :class:`ModeRows` for a spoof of ``rows`` (indices into
    system.sensors[sensor].c) against a chi2 test of ``tested_sensors`` at ``false_alarm``,
    the spoofer accepting alarm probability ``level`` per step."""
    from .rows import labelled_rows

    rows = np.asarray(rows, np.int64)
    tested_sensors = set(int(s) for s in tested_sensors)
    out = {}
    for m, lr in labelled_rows(system, layout).items():
        hit = (lr.sensor == sensor) & np.isin(lr.row, rows)
        slot = np.where(hit, np.searchsorted(rows, lr.row), -1)
        tested = np.isin(lr.sensor, list(tested_sensors))
        lam = noncentrality(level, false_alarm, int(tested.sum())) if tested.any() else 0.0
        out[int(m)] = ModeRows(lr.c, lr.r, slot.astype(np.int64), tested, lam)
    return out


@dataclass(frozen=True, eq=False)
class Terms:
    """The closed loop of a batch of runs along their mode paths, per step k (axis 0):
    ``ah`` (steps, runs, n, n) A L_N C_N; ``gamma`` (steps, runs, n, a) sqrt(lam_k) A L_A U_k
    in the spoofed rows' slots (U_k U_k' = S_AA, zero where a row is not attacked at k);
    ``free`` (steps, runs) bool: an attacked row untested and reaching the estimate;
    ``a``, ``bk`` (l, n) or (steps, l, n) B K: the constant parts of Phi_k."""

    ah: np.ndarray
    gamma: np.ndarray
    free: np.ndarray
    a: np.ndarray
    bk: np.ndarray


def gain_step(a: np.ndarray, w: np.ndarray, pi: np.ndarray, mr: ModeRows, attacking: bool,
              n_slots: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of one mode for runs with predicted covariance ``pi`` (K, n, n): the next
    Pi (eq. 18), A L_N C_N (K, n, n), sqrt(lam) A L_A U (K, n, n_slots) and the free flag
    (K,) (all rows are N when not ``attacking``)."""
    c = mr.c
    k_runs, n = pi.shape[0], a.shape[0]
    cp = c @ pi                                          # C Pi
    s = cp @ c.T + mr.r                                  # eq. (19)
    lt = np.linalg.solve(s, cp)                          # L' = S^-1 C Pi
    pf = pi - np.swapaxes(cp, 1, 2) @ lt
    nxt = a @ pf @ a.T + w
    nxt = 0.5 * (nxt + np.swapaxes(nxt, 1, 2))           # kept symmetric, as the flight's
    att = (mr.slot >= 0) & attacking
    al = a @ np.swapaxes(lt, 1, 2)                       # A L (K, n, b)
    ah = al[:, :, ~att] @ c[~att]
    gamma = np.zeros((k_runs, n, n_slots))
    free = np.zeros(k_runs, bool)
    if att.any():
        at = np.flatnonzero(att & mr.tested)
        au = np.flatnonzero(att & ~mr.tested)
        if au.size:
            free = np.any(np.abs(al[:, :, au]) > 0, axis=(1, 2))
        if at.size:
            u = np.linalg.cholesky(s[:, at][:, :, at])
            gamma[:, :, mr.slot[at]] = np.sqrt(mr.lam) * (al[:, :, at] @ u)
    return nxt, ah, gamma, free


def path_terms(a: np.ndarray, b: np.ndarray, k_gain: np.ndarray, w: np.ndarray,
               x0: np.ndarray, rows: dict[int, ModeRows], modes: np.ndarray,
               window: np.ndarray, n_slots: int) -> Terms:
    """:class:`Terms` of the runs of ``modes`` (runs, steps) (1-based, :class:`SensorLayout`
    numbering), the filter starting at Pi_0 = ``x0``, the spoof active at ``window`` (steps,)
    on ``n_slots`` rows; ``k_gain`` (l, n) or (steps, l, n) the tracker's K of eq. (15)."""
    runs, steps = modes.shape
    n = a.shape[0]
    pi = np.broadcast_to(np.asarray(x0, float), (runs, n, n)).copy()
    ah = np.zeros((steps, runs, n, n))
    gamma = np.zeros((steps, runs, n, n_slots))
    free = np.zeros((steps, runs), bool)
    for k in range(steps):
        nxt = a @ pi @ a.T + w                            # no measurement
        nxt = 0.5 * (nxt + np.swapaxes(nxt, 1, 2))
        for m in np.unique(modes[:, k]):
            mr = rows.get(int(m))
            if mr is None:
                continue
            idx = np.flatnonzero(modes[:, k] == m)
            nxt[idx], ah[k, idx], gamma[k, idx], free[k, idx] = gain_step(
                a, w, pi[idx], mr, bool(window[k]), n_slots)
        pi = nxt
    bk = b @ k_gain if k_gain.ndim == 2 else np.einsum("ij,kjl->kil", b, k_gain)
    return Terms(ah, gamma, free, np.asarray(a, float), bk)


def reach_at(terms: Terms, position: tuple[int, ...], times) -> np.ndarray:
    """(runs, len(times)) the clairvoyant reach at each step T of ``times``: the largest
    ||P xi_T|| over the spoofs with v_k' S_AA^-1 v_k <= lam_k at every step (inf where an
    untested attacked row came before T). ``position``: the reference states."""
    steps, runs, n, _ = terms.gamma.shape
    p = len(position)
    out = np.zeros((runs, len(times)))
    active = np.flatnonzero(np.any(terms.gamma != 0, axis=(1, 2, 3)) | terms.free.any(axis=1))
    if active.size == 0:
        return out
    first = int(active[0])
    at = terms.a.T
    for j, t in enumerate(times):
        t = int(t)
        if t <= first:
            continue
        lam_x = np.zeros((runs, n, p))
        lam_x[:, list(position), np.arange(p)] = 1.0
        lam_h = np.zeros((runs, n, p))
        grams = np.empty((t - first, runs, p, p))
        for k in range(t - 1, first - 1, -1):
            cz = np.swapaxes(terms.gamma[k], 1, 2) @ lam_h          # (runs, a, p)
            grams[k - first] = np.swapaxes(cz, 1, 2) @ cz
            bk = terms.bk if terms.bk.ndim == 2 else terms.bk[k]
            y = at @ lam_h
            ahty = np.swapaxes(terms.ah[k], 1, 2) @ lam_h
            new_x = at @ lam_x + ahty
            lam_h = y - ahty - bk.T @ (lam_x + lam_h)
            lam_x = new_x
        out[:, j] = largest_sum_of_norms(grams)
        out[terms.free[:t].any(axis=0), j] = np.inf
    return out


def _directions(p: int) -> np.ndarray:
    """Unit directions covering a half-circle (p = 2) or a hemisphere (p = 3)."""
    if p == 1:
        return np.ones((1, 1))
    if p == 2:
        th = np.arange(DIRECTIONS) * np.pi / DIRECTIONS
        return np.stack([np.cos(th), np.sin(th)], axis=1)
    i = np.arange(2 * DIRECTIONS) + 0.5                          # a Fibonacci hemisphere
    z = i / (2 * DIRECTIONS)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def largest_sum_of_norms(grams: np.ndarray) -> np.ndarray:
    """max over unit w of sum_k sqrt(w' G_k w), G_k = grams[k] (K, runs, p, p) -> (runs,):
    the best of a covering set of directions, then the ascent w <- grad / ||grad|| (each
    step raises the convex sum)."""
    k_terms, runs, p, _ = grams.shape
    dirs = _directions(p)
    outer = (dirs[:, :, None] * dirs[:, None, :]).reshape(len(dirs), p * p)
    vals = np.sqrt(np.maximum(grams.reshape(k_terms, runs, p * p) @ outer.T, 0)).sum(0)
    w = dirs[np.argmax(vals, axis=1)]                                  # (runs, p)
    best = vals.max(axis=1)
    for _ in range(ASCENT_STEPS):
        gw = np.einsum("krij,rj->kri", grams, w)
        norm = np.sqrt(np.maximum(np.einsum("kri,ri->kr", gw, w), 0))
        grad = np.sum(np.where(norm[..., None] > 0, gw / np.where(norm > 0, norm, 1)[..., None],
                               0), axis=0)
        g = np.linalg.norm(grad, axis=1)
        ok = g > 0
        w = np.where(ok[:, None], grad / np.where(ok, g, 1)[:, None], w)
        value = np.sqrt(np.maximum(np.einsum("krij,ri,rj->kr", grams, w, w), 0)).sum(0)
        if np.all(value <= best * (1 + 1e-12)):
            best = np.maximum(best, value)
            break
        best = np.maximum(best, value)
    return best


def reach_times(steps: int, points: int = 60) -> np.ndarray:
    """The steps the reach is reported at: about ``points`` evenly spaced, 0 and ``steps``
    included."""
    stride = max(1, int(np.ceil(steps / points)))
    return np.unique(np.append(np.arange(0, steps + 1, stride), steps))


def policy_reach(inputs, tracker, policy, alpha: float, wait: int, seed: int, runs: int,
                 integrity, times, lo: int = 0, hi: int | None = None) -> np.ndarray:
    """(hi - lo, len(times)) the clairvoyant reach of runs lo..hi-1 of ``policy`` (N, N) or
    (p, q) at ``alpha``, ``wait``: run i's mode path is ``simulate``'s run i for the same
    seed and runs (:func:`inputs.draw_runs`), the spoof and the chi2 test of ``integrity``
    (a :class:`spoof.Integrity` whose spoof has its ``level``), the tracker's K."""
    from .inputs import SensorLayout, as_policy, draw_runs, mode_paths_compiled

    hi = runs if hi is None else hi
    system = inputs.system
    spoof, det = integrity.spoof, integrity.detector
    layout = SensorLayout.build(system, wait)
    draws = draw_runs(seed, runs, range(lo, hi), inputs.A.shape[0], layout.b_max, inputs.steps)
    modes, _ = mode_paths_compiled(inputs, layout, as_policy(policy, system.n_selectable),
                                   alpha, draws)
    rows = attacked_rows(system, layout, spoof.sensor, spoof.rows, det.sensors, spoof.level,
                         det.level)
    terms = path_terms(inputs.A, inputs.B, np.asarray(tracker.K, float), inputs.W, inputs.X0,
                       rows, modes, spoof.active(inputs.steps), spoof.rows.size)
    return reach_at(terms, tuple(inputs.position_index), times)
