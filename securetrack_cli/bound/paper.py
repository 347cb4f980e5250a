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
    return kernel.solve_prepared(prepared, alpha, p, q, tol, max_iter, limit, PI_TRANSIENT,
                                 CERT_MARGIN)


def _prepared(block: System, wait: int) -> tuple:
    """The kernel's per-(block, D) arrays and the divergence limit, made once per block and
    D and kept on the block (searches evaluate one point at a time)."""
    from .kernels import paper as kernel

    memo = block.__dict__.setdefault("_paper_prepared", {})  # not a field: eq, repr unchanged
    if wait not in memo:
        a, w, c, v_gps, v_camera = block.paper_matrices()
        limit = DIVERGENCE_RATIO * max(float(np.trace(w)), 1e-300)
        memo[wait] = kernel.prepare(a, w, c, v_gps, v_camera, wait), limit
    return memo[wait]
