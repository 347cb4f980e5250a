"""The causal stealthy spoofer (``simulation.spoof.kind: stealthy``): at every spoofed step
it shifts the innovation of its rows by v_k with v_k' S_AA^-1 v_k = lam_k exactly (the
noncentrality of :func:`reach.noncentrality` at the spoof's ``level``), pushing where the
deviation grows most given what it knows: the modes flown so far (so its own copy of the
filter's Pi_k and of the deviation xi_k = (dx_k, dx^_k), :mod:`reach`'s closed loop) and the
chain's law of the future (the stationary probability of each mode).

Its push: v_k = sqrt(lam_k) U_k z, z = Gamma_k' h / ||Gamma_k' h|| with h the sensitivity of
sum_{j=1..H} w' P dx_{k+j} to xi_{k+1} through the law-averaged loop
Phi = sum_m pi_m Phi_m (Phi_m at the attacker's Pi_{k+1}; the attacked rows are its own
again, so only the other rows pull back), w the unit direction of its deviation P dx_k (the
first reference state while it is zero). The offset added to the readings is
v_k - C_A (dx_k - dx^_k). Its deviation never exceeds the clairvoyant reach
(:func:`reach.reach_at`) of the path flown: it is one of the spoofs that bound covers.

:func:`stealthy_step` is one step, a pure function of (the law, the state, k, the modes of
step k): any closed loop (numpy or compiled) can call it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .reach import ModeRows, attacked_rows, gain_step

#: Steps ahead the spoofer weighs (its horizon H).
HORIZON = 50


@dataclass(frozen=True, eq=False)
class StealthyLaw:
    """What the spoofer knows: A, B, W, the tracker's B K ((n, n) or (steps, n, n)), every
    measuring mode's :class:`reach.ModeRows`, the spoofed rows' C (n_slots, n), the spoofed
    steps ``window`` (steps,), the reference states ``position``, ``law`` (n_modes + 1,)
    the stationary probability of each mode (index 0 unused); ``push`` (optional): the
    direction rule ``push(k, z) -> z'`` with ||z'|| <= 1 applied to the steered unit z."""

    a: np.ndarray
    b: np.ndarray
    w: np.ndarray
    bk: np.ndarray
    rows: dict[int, ModeRows]
    c_slots: np.ndarray
    window: np.ndarray
    position: tuple[int, ...]
    law: np.ndarray
    push: Callable | None = None


def initial_state(law: StealthyLaw, x0: np.ndarray, runs: int) -> tuple[np.ndarray, ...]:
    """(Pi_0 (runs, n, n), dx_0, dx^_0 (runs, n)): the filter's start, no deviation."""
    n = law.a.shape[0]
    return (np.broadcast_to(np.asarray(x0, float), (runs, n, n)).copy(),
            np.zeros((runs, n)), np.zeros((runs, n)))


def stealthy_step(law: StealthyLaw, state: tuple[np.ndarray, ...], k: int,
                  mode: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """One step: (the next state, the offset (runs, n_slots) added to the spoofed rows at
    step k, zero where they are not measured or outside the window), for the runs' modes
    ``mode`` (runs,) at step k."""
    pi, dx, dxh = state
    runs, n = dx.shape
    n_slots = law.c_slots.shape[0]
    bk = law.bk if law.bk.ndim == 2 else law.bk[k]
    attacking = bool(law.window[k])
    nxt = np.einsum("ij,rjk,lk->ril", law.a, pi, law.a) + law.w
    nxt = 0.5 * (nxt + np.swapaxes(nxt, 1, 2))
    ah = np.zeros((runs, n, n))
    gamma = np.zeros((runs, n, n_slots))
    basis = np.zeros((runs, n_slots, n_slots))
    for m in np.unique(mode):
        mr = law.rows.get(int(m))
        if mr is None:
            continue
        idx = np.flatnonzero(mode == m)
        nxt[idx], ah[idx], gamma[idx], _ = gain_step(law.a, law.w, pi[idx], mr, attacking,
                                                     n_slots)
        if attacking:
            basis[idx] = _shift_basis(pi[idx], mr, n_slots)
    e = dx - dxh
    offset = np.zeros((runs, n_slots))
    z = np.zeros((runs, n_slots))
    hit = np.any(gamma != 0, axis=(1, 2))
    if hit.any():
        i = np.flatnonzero(hit)
        h = _sensitivity(law, nxt[i], dx[i], bk, k)
        g = np.einsum("rna,rn->ra", gamma[i], h)
        norm = np.linalg.norm(g, axis=1)
        zi = np.where(norm[:, None] > 0, g / np.where(norm > 0, norm, 1)[:, None], 0.0)
        flat = np.flatnonzero(norm == 0)   # no gradient: the first row that moves x^
        zi[flat, np.argmax(np.any(gamma[i][flat] != 0, axis=1), axis=1)] = 1.0
        if law.push is not None:
            zi = law.push(k, zi)
        z[i] = zi
        v = np.einsum("rab,rb->ra", basis[i], zi)
        offset[i] = v - e[i] @ law.c_slots.T
    dx_next = dx @ law.a.T - dxh @ bk.T
    dxh_next = dxh @ law.a.T + np.einsum("rij,rj->ri", ah, e) \
        + np.einsum("ria,ra->ri", gamma, z) - dxh @ bk.T
    return (nxt, dx_next, dxh_next), offset


def _shift_basis(pi: np.ndarray, mr: ModeRows, n_slots: int) -> np.ndarray:
    """sqrt(lam) U (K, n_slots, n_slots) in the tested attacked rows' slots, U U' = S_AA."""
    at = np.flatnonzero((mr.slot >= 0) & mr.tested)
    out = np.zeros((pi.shape[0], n_slots, n_slots))
    if at.size:
        c = mr.c[at]
        s = c @ pi @ c.T + mr.r[np.ix_(at, at)]
        out[:, mr.slot[at][:, None], mr.slot[at][None, :]] = np.sqrt(mr.lam) * \
            np.linalg.cholesky(s)
    return out


def _sensitivity(law: StealthyLaw, pi_next: np.ndarray, dx: np.ndarray, bk: np.ndarray,
                 k: int) -> np.ndarray:
    """The h-part (K, n) of sum_{j=1..H} (Phi')^{j-1} [P' w; 0] (Horner) through the law-averaged
    loop at the attacker's Pi_{k+1} (the modes' other rows pull back, the attacked are its)."""
    runs, n = dx.shape
    steps, n_slots = law.window.shape[0], law.c_slots.shape[0]
    attacking = bool(law.window[min(k + 1, steps - 1)])
    ah = np.zeros((runs, n, n))
    for m, mr in law.rows.items():
        if m < law.law.size and law.law[m] > 0:
            ah += law.law[m] * gain_step(law.a, law.w, pi_next, mr, attacking, n_slots)[1]
    pos = list(law.position)
    d = dx[:, pos]
    norm = np.linalg.norm(d, axis=1)
    wdir = np.zeros_like(d)
    wdir[:, 0] = 1.0
    big = norm > 1e-12
    wdir[big] = d[big] / norm[big, None]
    target = np.zeros((runs, n))
    target[:, pos] = wdir
    lam_x, lam_h = target.copy(), np.zeros((runs, n))
    at = law.a.T
    for _ in range(HORIZON - 1):
        ahty = np.einsum("rji,rj->ri", ah, lam_h)
        new_x = lam_x @ at.T + ahty + target
        lam_h = lam_h @ at.T - ahty - (lam_x + lam_h) @ bk
        lam_x = new_x
    return lam_h


def stealthy_law(inputs, tracker, layout, spoof, detector,
                 law: np.ndarray | None = None) -> StealthyLaw:
    """What the stealthy spoofer of ``spoof`` (a :class:`spoof.Spoof`) knows for these
    :class:`inputs.SimulationInputs`, tracker and :class:`inputs.SensorLayout`: the closed
    loop, the rows of every mode against ``detector``'s chi2 test at its level, the
    chain's ``law`` (None: every mode alike)."""
    system = inputs.system
    rows = attacked_rows(system, layout, spoof.sensor, spoof.rows, detector.sensors,
                         spoof.level, detector.level)
    if law is None:
        law = np.ones(layout.n_modes + 1) / layout.n_modes
        law[0] = 0.0
    kg = np.asarray(tracker.K, float)
    b = np.asarray(inputs.B, float)
    bk = b @ kg if kg.ndim == 2 else np.einsum("ij,kjl->kil", b, kg)
    return StealthyLaw(np.asarray(inputs.A, float), b, np.asarray(inputs.W, float), bk, rows,
                       np.asarray(system.sensors[spoof.sensor].c, float)[spoof.rows],
                       spoof.active(inputs.steps), tuple(inputs.position_index),
                       np.asarray(law, float), spoof.push)
