"""The steady-state upper bound on the Kalman error covariance (paper eqs. 20-24): the
entry points, for any system.

The bound is the fixed point of eq. (22),

    pi_j Pibar_j = sum_i p_ij pi_i g_j(Pibar_i),           j = 1..m,

with g_j the Riccati map of eq. (21) (:mod:`securetrack_cli.bound.maps`). It is solved for
Y_j = pi_j Pibar_j, so transient modes (pi_j = 0) need no division; J_est = tr(sum_j Y_j)
= tr(Pibar).

How it is solved, for every system alike:

* decoupling (:mod:`securetrack_cli.bound.decouple`): independent blocks from the
  sparsity of the matrices, equal blocks (up to signs) solved once;
* folding: wait modes that measure nothing are linear maps and fold into powers of A;
* policy iteration (Newton's method for this concave monotone map): h_j is the minimum
  over gains K of (A - K C) Y (A - K C)' + pi (W + K R K'). For fixed gains eq. (22) is
  a linear (coupled Stein) equation; its solution is positive definite *iff* the gains
  stabilise the jump system, which certifies the fixed point exists. From there each
  gain update decreases the iterate monotonically to the fixed point, quadratically.
  Stabilising gains come from the previous grid point's solution (warm start) or from
  plain value iteration Y <- F(Y) started at 0;
* divergence: value iteration from 0 increases monotonically to the fixed point if it
  exists. A point is +inf when no stabilising gains are found and the iterate exceeds
  DIVERGENCE_RATIO * tr(W), or when ``max_iter`` value iterations do not certify it,
  or (immediately) when no recurrent mode measures and A is not Schur.

A system with the paper's structure goes to the specialised kernel
(:mod:`securetrack_cli.bound.paper`), every other one to the general kernel
(:mod:`securetrack_cli.bound.general`); callers never choose.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model.system import System
from .decouple import decouple
from .limits import CERT_MARGIN, DIVERGENCE_RATIO


@dataclass(frozen=True)
class Capabilities:
    """What the bound does for one system, so no caller asks how: ``kernel``, the
    compiled solver of eq. (22) ('paper': the specialised kernel of the paper's structure,
    :mod:`.paper`; 'general': :mod:`.general`); ``compiled_derivatives``, whether the
    exact derivatives are compiled (dJ/dp, dJ/dq, dJ/dalpha of two selectable sensors,
    and for the general kernel along any direction of an N x N policy:
    :mod:`.kernels.paper_adjoint`, :mod:`.kernels.general_adjoint`)."""

    kernel: str
    compiled_derivatives: bool


def capabilities(system: System) -> Capabilities:
    """The :class:`Capabilities` of ``system``'s bound."""
    paper = system.paper_matrices() is not None
    return Capabilities("paper" if paper else "general",
                        system.n_selectable == 2 or not paper)


def ready(system: System, notice: Callable[[str], None] | None = None,
            derivatives: bool = False, load: bool = True) -> System:
    """Get ``system`` ready for many evaluations, possibly on worker processes: compile
    (or, with ``load``, load) the kernel it needs, once, here (``notice(line)`` first if it
    must be compiled: the first run after an install), so workers only load it; with
    ``derivatives``, the compiled derivatives of the paper's structure too (where the
    system has it). Without ``load`` a kernel numba's cache holds is left to whichever
    process calls it first (a parallel run whose parent never calls it saves the second
    or more of loading; a run that times its first points must load first). Decouples the
    system (the blocks travel with it when it is pickled). Returns the system."""
    from .kernels.compile import (ADJOINT, GENERAL, GENERAL_ADJOINT, PAPER, ensure_compiled,
                                  is_compiled)

    can = capabilities(system)
    paper = can.kernel == "paper"
    for kernel in (PAPER if paper else GENERAL,) + (
            ((ADJOINT if paper else GENERAL_ADJOINT),)
            if can.compiled_derivatives and derivatives else ()):
        if load or not is_compiled(kernel):
            ensure_compiled(kernel, notice)
    decouple(system)
    return system


def j_est_matrices(system: System, policies: np.ndarray, *, alpha: float, wait: int,
                   tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est = tr(Pibar) of eq. (22) for switching matrices ``policies`` (..., N, N)
    (row i: after selectable sensor i measures or is tried and jammed, the next sensor),
    shape (...); +inf where the bound diverges, NaN where the chain has no unique
    stationary distribution. For N = 2, policy [[1-p, p], [q, 1-q]] is eq. (5)'s (p, q).
    """
    from . import general

    policies = np.asarray(policies, dtype=float)
    n_sel = system.n_selectable
    if policies.shape[-2:] != (n_sel, n_sel):
        raise ValueError(f"policies must be (..., {n_sel}, {n_sel}) for {n_sel} selectable "
                         f"sensors, got {policies.shape}")
    shape = policies.shape[:-2]
    flat = policies.reshape((-1, n_sel, n_sel))
    if capabilities(system).kernel == "paper":
        return _paper_points(system, wait, alpha, flat[:, 0, 1], flat[:, 1, 0], tol,
                             max_iter).reshape(shape)
    total = np.zeros(flat.shape[0])
    if flat.shape[0]:
        state = general.chain_state(system, int(wait), float(alpha), flat)  # shared by blocks
        for blk in decouple(system):
            limit = DIVERGENCE_RATIO * max(float(np.trace(blk.system.w)), 1e-300)
            total += blk.multiplicity * general.solve_block(
                blk.system, int(wait), float(alpha), flat, tol, max_iter, limit, CERT_MARGIN,
                state)
    return total.reshape(shape)


def j_est_points(system: System, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
                 tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est = tr(Pibar(p, q)) of eq. (22) at points p, q (same shape) of a two-sensor
    system; +inf if divergent, NaN at p = q = 0 (no unique stationary distribution)."""
    if capabilities(system).kernel != "paper":
        from ..model.chain import policy_matrix

        return j_est_matrices(system, policy_matrix(p, q), alpha=alpha, wait=wait, tol=tol,
                              max_iter=max_iter)
    return _paper_points(system, wait, alpha, p, q, tol, max_iter)


def _paper_points(system: System, wait: int, alpha: float, p, q, tol: float,
                  max_iter: int) -> np.ndarray:
    from . import paper

    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shape = np.broadcast(p, q).shape
    pf = np.broadcast_to(p, shape).ravel()
    qf = np.broadcast_to(q, shape).ravel()
    valid = (pf + qf) > 0
    total = np.zeros(pf.size)
    idx = np.flatnonzero(valid)
    for blk in decouple(system):
        total[idx] += blk.multiplicity * paper.solve_block(blk.system, wait, alpha, pf[idx],
                                                           qf[idx], tol, max_iter)
    total[~valid] = np.nan
    return total.reshape(shape)


def gradient_paper_points(system: System, wait: int, alpha: float, p, q, tol: float = 1e-12,
                          max_iter: int = 100_000,
                          work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J_est (K,) and (K, 3) dJ/dp, dJ/dq, dJ/dalpha at points (p, q) (K,) of a system of
    the paper's structure, from the compiled adjoint of each block
    (:func:`securetrack_cli.bound.paper.gradient_block`); NaN where not computed.
    ``work``: a dict one caller keeps across calls at one (D, alpha) (warm starts)."""
    from . import paper

    p = np.atleast_1d(np.asarray(p, dtype=float))
    q = np.atleast_1d(np.asarray(q, dtype=float))
    valid = (p + q) > 0
    idx = np.flatnonzero(valid)
    total = np.zeros(p.size)
    grads = np.zeros((p.size, 3))
    for k, blk in enumerate(decouple(system)):
        j, g = paper.gradient_block(blk.system, wait, alpha, p[idx], q[idx], tol, max_iter,
                                    None if work is None else work.setdefault((wait, k), {}))
        total[idx] += blk.multiplicity * j
        grads[idx] += blk.multiplicity * g
    total[~valid] = np.nan
    grads[~valid] = np.nan
    grads[~np.isfinite(total)] = np.nan
    return total, grads


def gradient_general_points(system: System, wait: int, alpha: float, p, q,
                            tol: float = 1e-12, max_iter: int = 100_000,
                            work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J_est (K,) and (K, 3) dJ/dp, dJ/dq, dJ/dalpha at points (p, q) (K,) of a two-sensor
    system of the general kernel, from the compiled adjoint of each block
    (:func:`securetrack_cli.bound.general.gradient_block`), one-sided into the box on its
    faces; NaN where not computed. Where a direction makes a transient mode recurrent
    (dJ/dp at p = 0, dJ/dq at q = 0, dJ/dalpha at alpha = 0 or 1) the derivative is the
    limit of the interior one, extrapolated (Richardson) from FACE_STEP and 2 FACE_STEP
    inside, as :func:`securetrack_cli.bound.paper.gradient_block` takes it. ``work``: a
    dict one caller keeps across calls at one (D, alpha) (warm starts at this alpha)."""
    from .paper import FACE_STEP

    p = np.atleast_1d(np.asarray(p, dtype=float))
    q = np.atleast_1d(np.asarray(q, dtype=float))
    j, g = _general_gradient(system, int(wait), float(alpha), p, q, tol, max_iter, work)
    h = FACE_STEP
    for k, x in ((0, p), (1, q)):
        idx = np.flatnonzero(np.isfinite(j) & np.isnan(g[:, k]) & ((x == 0.0) | (x == 1.0)))
        if idx.size:
            pp, qq = np.repeat(p[idx], 2), np.repeat(q[idx], 2)
            inward = np.where(x[idx] == 0.0, 1.0, -1.0)
            (pp if k == 0 else qq)[:] += np.repeat(inward, 2) * np.tile([h, 2 * h], idx.size)
            _, inside = _general_gradient(system, int(wait), float(alpha), pp, qq, tol,
                                          max_iter, work)
            g[idx, k] = 2 * inside[0::2, k] - inside[1::2, k]
    idx = np.flatnonzero(np.isfinite(j) & np.isnan(g[:, 2]))
    if idx.size and alpha in (0.0, 1.0):
        side = 1.0 if alpha == 0.0 else -1.0
        _, g1 = _general_gradient(system, int(wait), alpha + side * h, p[idx], q[idx], tol,
                                  max_iter)
        _, g2 = _general_gradient(system, int(wait), alpha + 2 * side * h, p[idx], q[idx],
                                  tol, max_iter)
        g[idx, 2] = 2 * g1[:, 2] - g2[:, 2]
    g[~np.isfinite(j)] = np.nan
    return j, g


def _general_gradient(system, wait, alpha, p, q, tol, max_iter, work=None):
    """:func:`gradient_general_points` without the faces' limits (``work``: its own, at
    this alpha only)."""
    from ..model.chain import policy_matrix
    from . import general

    valid = (p + q) > 0
    idx = np.flatnonzero(valid)
    total = np.zeros(p.size)
    grads = np.zeros((p.size, 3))
    if idx.size:
        pols = policy_matrix(p[idx], q[idx])
        state = general.chain_state(system, wait, alpha, pols)  # shared by the blocks
        dchain = general.chain_derivatives(system, wait, alpha, pols, state)
        for k, blk in enumerate(decouple(system)):
            limit = DIVERGENCE_RATIO * max(float(np.trace(blk.system.w)), 1e-300)
            j, g = general.gradient_block(blk.system, wait, alpha, pols, tol, max_iter, limit,
                                          CERT_MARGIN, state, dchain,
                                          None if work is None else
                                          work.setdefault((wait, alpha, k), {}))
            total[idx] += blk.multiplicity * j
            grads[idx] += blk.multiplicity * g
    total[~valid] = np.nan
    grads[~valid] = np.nan
    return total, grads


def gradient_matrices(system: System, policies: np.ndarray, directions: np.ndarray, *,
                      alpha: float, wait: int, tol: float = 1e-12,
                      max_iter: int = 100_000,
                      work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J_est (K,) at switching matrices ``policies`` (K, N, N) of a system of the general
    kernel and (K, D + 1) its derivatives along ``directions`` (K, D, N, N) of each
    policy (rows summing to 0), then along alpha, from the compiled adjoint of each block
    (:func:`securetrack_cli.bound.general.gradient_block`). NaN where not computed: no
    unique stationary distribution, J not finite, or a direction that makes a transient
    mode recurrent (the caller takes the limit from inside). ``work``: a dict one caller
    keeps across calls at one (D, alpha) (warm starts)."""
    from . import general

    if capabilities(system).kernel != "general":
        raise ValueError("gradient_matrices: the general kernel's systems only")
    policies = np.asarray(policies, dtype=float)
    directions = np.asarray(directions, dtype=float)
    K, D = directions.shape[0], directions.shape[1]
    total = np.zeros(K)
    grads = np.zeros((K, D + 1))
    if K:
        state = general.chain_state(system, int(wait), float(alpha), policies)
        dchain = general.chain_derivatives(system, int(wait), float(alpha), policies, state,
                                           directions)
        for k, blk in enumerate(decouple(system)):
            limit = DIVERGENCE_RATIO * max(float(np.trace(blk.system.w)), 1e-300)
            j, g = general.gradient_block(blk.system, int(wait), float(alpha), policies, tol,
                                          max_iter, limit, CERT_MARGIN, state, dchain,
                                          None if work is None else
                                          work.setdefault((int(wait), float(alpha), k), {}))
            total += blk.multiplicity * j
            grads += blk.multiplicity * g
    grads[~np.isfinite(total)] = np.nan
    return total, grads


def j_est_slice(system: System, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
               tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est over the grid p x q of a two-sensor system, shape (n_p, n_q) (one (D, alpha)
    slice of a sweep)."""
    pp, qq = np.meshgrid(np.asarray(p, float), np.asarray(q, float), indexing="ij")
    return j_est_points(system, wait, alpha, pp, qq, tol, max_iter)


def grid_optimum(j: np.ndarray, p: np.ndarray, q: np.ndarray,
            rtol: float = 1e-7) -> tuple[float, float, float]:
    """Optimal policy (p*, q*, J*) over a grid J (n_p, n_q) (eq. 24).

    Values within ``rtol`` (relative) of the minimum are ties, broken towards the largest
    p + q, then the largest q. NaN cells are ignored; if every cell is +inf or NaN, the
    optimum does not exist: (nan, nan, inf).
    """
    j = np.asarray(j, dtype=float)
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    finite = np.isfinite(j)
    if not finite.any():
        return float("nan"), float("nan"), float("inf")
    jmin = np.min(j[finite])
    ties = finite & (j <= jmin + rtol * abs(jmin))
    ip, iq = np.nonzero(ties)
    score = p[ip] + q[iq]
    best = np.flatnonzero(np.isclose(score, score.max(), rtol=0, atol=1e-12))
    pick = best[np.argmax(q[iq[best]])]
    return float(p[ip[pick]]), float(q[iq[pick]]), float(j[ip[pick], iq[pick]])
