"""Eq. (22) for the paper's structure: the specialised kernel of one decoupled block.

The paper's structure (:meth:`~securetrack_cli.model.system.System.paper_matrices`):
Bernoulli jamming that removes S1's (the GPS's) measurement, S1 without a wait, an
unjammed S2 (the camera) reading the same C, no always-on sensor. Its chain is eq. (5)
with m = D + 3 modes. The folded system has three unknowns, Y_1 (GPS), Y_2 (GPS jammed)
and Y_m (camera measuring); with h1, hc the GPS and camera measurement updates of
eq. (21) in perspective form and h0 = A Y A' + pi W (no measurement):

    Y_1 = (1-p)(1-a)[h1(Y_1) + h1(Y_2)] + q(1-a) h1(Y_m)
    Y_2 = (1-p) a  [h0(Y_1) + h0(Y_2)] + q a   h0(Y_m)
    D = 0:  Y_m = p [hc(Y_1) + hc(Y_2)] + (1-q) hc(Y_m)
    D >= 1: Y_m = hc(A^D M A^D' + pi_c S_D, pi_c),  M = p (Y_1 + Y_2) + (1-q) Y_m,
            S_D = sum_{l<D} A^l W A^l'; the wait modes hold A^l M A^l' + pi_c S_l.

Solved point by point by the compiled kernel (:mod:`securetrack_cli.bound.kernels.paper`):
policy iteration (Newton's method for this concave, monotone map), warm-started along
the grid line, with value iteration from 0 where no start is certified.
"""
from __future__ import annotations

import numpy as np

from ..model.system import System
from .limits import CERT_MARGIN, DIVERGENCE_RATIO, PI_TRANSIENT


def solve_block(block: System, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
                tol: float, max_iter: int) -> np.ndarray:
    """J of one block of the paper's structure at points (p, q), shape (K,); +inf where the
    bound diverges."""
    from .kernels import paper as kernel

    prepared, limit = _prepared(block, int(wait))
    return kernel.solve_block_arrays(prepared, alpha, p, q, tol, max_iter, limit, PI_TRANSIENT,
                                 CERT_MARGIN)


def _prepared(block: System, wait: int) -> tuple:
    """The kernel's per-(block, D) arrays and the divergence limit, made once per block and
    D and kept on the block (searches evaluate one point at a time)."""
    from .kernels import paper as kernel

    memo = block.__dict__.setdefault("_paper_prepared", {})  # not a field: eq, repr unchanged
    if wait not in memo:
        a, w, c, v_gps, v_camera = block.paper_matrices()
        limit = DIVERGENCE_RATIO * max(float(np.trace(w)), 1e-300)
        memo[wait] = kernel.block_arrays(a, w, c, v_gps, v_camera, wait), limit
    return memo[wait]


#: Step of the limit from inside along a direction that makes a transient mode recurrent.
FACE_STEP = 1e-8


def gradient_block(block: System, wait: int, alpha: float, p: np.ndarray, q: np.ndarray,
                   tol: float, max_iter: int,
                   work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J (K,) and (K, 3) dJ/dp, dJ/dq, dJ/dalpha of one block of the paper's structure at
    points (p, q) (the compiled adjoint, :mod:`securetrack_cli.bound.kernels.paper_adjoint`),
    one-sided into the box on its faces; NaN where not computed.

    On a face where a direction makes a transient mode recurrent (dJ/dp at p = 0, dJ/dq at
    q = 0, dJ/dalpha at alpha = 0 or 1) the derivative is the limit of the interior one,
    extrapolated (Richardson) from FACE_STEP and 2 FACE_STEP inside: J is smooth up to
    the face, so the error is O(FACE_STEP^2). Along the faces p = 0 and q = 0 J is
    constant in the other coordinate: that derivative is 0. ``work``: a dict kept by one
    caller across calls at this alpha: its kernel buffers, whose last solutions
    warm-start the next call (a search's points are close to each other)."""
    from .kernels import paper as kernel

    prepared, limit = _prepared(block, int(wait))

    def run(a, pp, qq):
        buffers = None
        if work is not None and a == alpha:
            buffers = work.get("buffers")
            if buffers is None:
                buffers = work["buffers"] = kernel.new_work(prepared, gradient=True)
        return kernel.solve_block_arrays(prepared, a, pp, qq, tol, max_iter, limit, PI_TRANSIENT,
                                     CERT_MARGIN, gradient=True, work=buffers)

    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    j, grads = run(alpha, p, q)
    h = FACE_STEP
    for k, face in ((0, p == 0.0), (1, q == 0.0)):
        idx = np.flatnonzero(face & np.isfinite(j))
        if idx.size:
            pp = np.repeat(p[idx], 2)
            qq = np.repeat(q[idx], 2)
            steps = np.tile([h, 2 * h], idx.size)
            (pp if k == 0 else qq)[:] += steps
            _, inside = run(alpha, pp, qq)
            grads[idx, k] = 2 * inside[0::2, k] - inside[1::2, k]
            grads[idx, 1 - k] = 0.0
    if alpha in (0.0, 1.0):
        side = 1.0 if alpha == 0.0 else -1.0
        idx = np.flatnonzero(np.isfinite(j))
        _, g1 = run(alpha + side * h, p[idx], q[idx])
        _, g2 = run(alpha + 2 * side * h, p[idx], q[idx])
        grads[idx, 2] = 2 * g1[:, 2] - g2[:, 2]
    return j, grads
