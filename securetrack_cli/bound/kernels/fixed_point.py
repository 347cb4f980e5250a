"""The fixed-point skeleton of both compiled kernels of eq. (22), written once.

A kernel supplies four maps on its unknowns Y (an (u, n, n) array) and one tuple ``ctx``
of everything else they read (matrices, buffers, the point's probabilities):

* ``evaluate(y, out, ctx) -> bool``: policy evaluation at the gains optimal for y, the
  linear eq. (22) solved into out; False if singular or not finite;
* ``apply(y, new, ctx) -> bool``: one value iteration, new = F(y);
* ``trace(y, ctx) -> float``: J = tr of every mode's Y;
* ``certified(z, ctx) -> bool``: every recurrent Y_j > margin * pi_j * lambda_min(W), i.e.
  the gains of z stabilise the jump system (a policy evaluation is positive definite iff
  they do).

:func:`build` compiles, for those maps and one flag set (:mod:`.flags`), the algorithm
both kernels share:

* certified policy iteration (Newton's method for this concave, monotone map) from a
  certified start: J decreases monotonically; stopping rule
  :func:`~.common.newton_step`;
* warm start from the previous points' solutions (a history of three, newest first, with
  their positions): along equally spaced points the linear (two points) or quadratic
  (three) extrapolation, whose error is O(h^2) or O(h^3) instead of O(h); a start that is
  not certified, or from which Newton fails, falls back to the last solution;
* else value iteration from 0, tried for a certificate at iterations 1, 2, 3, 4, 6,
  9, ... (each next try at max(k + 1, 1.5 k)); accepted on its own when its estimated
  remaining error, inc * r / (1 - r) with r the ratio of the last two increments, is below
  ``tol`` relative; +inf when the trace is not finite or exceeds ``limit`` (divergence) or
  after ``max_iter`` iterations.

How it is compiled (measured on the Fig. 2 slices, CPU time against the kernels that each
wrote this loop themselves): Newton is one compiled function per kernel, and every other
part is inlined by numba into the kernel's entry point; a kernel whose points cost a few
microseconds inlines its maps into them too (:mod:`.paper`). With every part a plain call
the slices took 35-45 % longer (each call passes and unpacks the ctx tuple, a reference
count update for every array in it); with Newton inlined as well, 4-5 % faster, but the
paper kernel's first compile took twice as long (a copy of its policy evaluation per
inlined call). The paper kernel's copy is compiled without reference counting
(:data:`.flags.FAST`), which makes that call cheap: its slices then take 27 % less CPU
than with Newton inlined and counted. Nothing here is cached on its own (one source, two
flag sets): the machine code is cached with the entry point.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..limits import MAX_NEWTON
from .common import copy3, newton_step, zero3
from .flags import inline, inner

#: Points closer than this in every coordinate are treated as equally spaced (grid rounding).
GRID_EPS = 1e-9


def build(flags: dict, evaluate, apply, trace, certified) -> tuple:
    """The skeleton compiled with ``flags`` for one kernel's maps (see the module
    docstring): (solve, push) with

    * ``solve(ctx, hist, hpos, n_hist, pos, warm, z, znew, y, ynew, tol, max_iter, limit,
      try_newton) -> (J, n_hist)``: one point, its solution into z (+inf on divergence).
      hist (3, u, n, n) and hpos (3, d) hold the last n_hist certified solutions and
      their positions, newest first; pos (d,) is this point's position; warm, znew, y,
      ynew (u, n, n) are buffers. ``try_newton`` False skips every policy evaluation
      (value iteration alone). A certified solution joins the history (the n_hist
      returned counts it); an uncertified one empties it (0).
    * ``push(hist, hpos, n_hist, z, pos) -> n_hist``: z, certified at pos, into the
      history.
    """
    jit = njit(**dict(inline(flags), cache=False))  # inlined into the entry point

    @njit(**dict(inner(flags), cache=False))  # a call: one copy of the inlined maps
    def newton(ctx, start, z, znew, tol):
        """Policy iteration from the gains of start, whose evaluation must be certified;
        (J, converged), the solution into z. (One call of evaluate: a kernel's inlined
        maps are compiled once per call site.)"""
        j = np.inf
        r_prev = np.inf
        for k in range(MAX_NEWTON + 1):
            if not evaluate(start if k == 0 else z, znew, ctx):
                return np.nan, False
            jnew = trace(znew, ctx)
            if k == 0:  # the start's evaluation
                if not certified(znew, ctx):
                    return np.nan, False
                copy3(z, znew)
                j = jnew
                continue
            state, r = newton_step(j, jnew, r_prev, tol)
            if state == 0:
                return np.nan, False
            copy3(z, znew)
            if state == 2:
                if not certified(z, ctx):
                    return np.nan, False
                return jnew, True
            j, r_prev = jnew, r
        return np.nan, False

    @jit
    def extrapolate(hist, hpos, n_hist, pos, warm):
        """warm = the quadratic (3 solutions) or linear (2) extrapolation to pos when the
        history's points and pos are equally spaced, else the last solution; the order."""
        order = 0
        if n_hist >= 2:
            order = 1
            for c in range(pos.shape[0]):
                step = hpos[0, c] - hpos[1, c]
                if abs(pos[c] - hpos[0, c] - step) > GRID_EPS:
                    order = 0
            if order == 1 and n_hist >= 3:
                order = 2
                for c in range(pos.shape[0]):
                    step = hpos[0, c] - hpos[1, c]
                    if abs(hpos[1, c] - hpos[2, c] - step) > GRID_EPS:
                        order = 1
        if order == 0:
            copy3(warm, hist[0])
            return 0
        c0, c1, c2 = (2.0, -1.0, 0.0) if order == 1 else (3.0, -3.0, 1.0)
        for k in range(warm.shape[0]):
            for i in range(warm.shape[1]):
                for j in range(warm.shape[2]):
                    warm[k, i, j] = c0 * hist[0, k, i, j] + c1 * hist[1, k, i, j] \
                        + c2 * hist[2, k, i, j]
        return order

    @jit
    def warm_start(ctx, hist, hpos, n_hist, pos, warm, z, znew, tol):
        """Newton from the extrapolated history, else from the last solution: J, or NaN
        if neither start is certified and converges."""
        order = extrapolate(hist, hpos, n_hist, pos, warm)
        for attempt in range(2):
            if attempt == 1:
                if order == 0:
                    break
                copy3(warm, hist[0])  # the extrapolation failed: the last solution
            jn, conv = newton(ctx, warm, z, znew, tol)
            if conv:
                return jn
        return np.nan

    @jit
    def value_iteration(ctx, y, ynew, z, znew, tol, max_iter, limit, try_newton):
        """Value iteration from 0 with certification tries (module docstring): (J,
        certified), the solution into z; +inf on divergence."""
        zero3(y)
        j_prev = 0.0
        inc_prev = np.nan
        next_try = 1
        for k in range(1, max_iter + 1):
            if not apply(y, ynew, ctx):
                break
            copy3(y, ynew)
            if k == next_try and try_newton:
                next_try = max(next_try + 1, int(next_try * 1.5))
                jn, conv = newton(ctx, y, z, znew, tol)
                if conv:
                    return jn, True
            jv = trace(y, ctx)
            if not math.isfinite(jv) or jv > limit:
                break
            inc = jv - j_prev
            if inc == 0.0:
                copy3(z, y)
                return jv, False
            if inc_prev > 0.0:
                r = inc / inc_prev
                if r < 1.0 and inc * r / (1.0 - r) <= tol * jv and inc <= tol * jv:
                    copy3(z, y)
                    return jv, False
            j_prev, inc_prev = jv, inc
        return np.inf, False

    @jit
    def push(hist, hpos, n_hist, z, pos):
        copy3(hist[2], hist[1])
        copy3(hist[1], hist[0])
        copy3(hist[0], z)
        for c in range(pos.shape[0]):
            hpos[2, c] = hpos[1, c]
            hpos[1, c] = hpos[0, c]
            hpos[0, c] = pos[c]
        return min(n_hist + 1, 3)

    @jit
    def solve(ctx, hist, hpos, n_hist, pos, warm, z, znew, y, ynew, tol, max_iter, limit,
              try_newton):
        if n_hist > 0 and try_newton:
            jn = warm_start(ctx, hist, hpos, n_hist, pos, warm, z, znew, tol)
            if not math.isnan(jn):
                return jn, push(hist, hpos, n_hist, z, pos)
        jv, cert = value_iteration(ctx, y, ynew, z, znew, tol, max_iter, limit, try_newton)
        return jv, (push(hist, hpos, 0, z, pos) if cert else 0)

    return solve, push
