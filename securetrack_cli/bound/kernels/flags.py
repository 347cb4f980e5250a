"""The compiler flags of every compiled function of the bound, defined once.

Three sets, side by side, because the numbers are pinned (the Fig. 2 cube, a bursty cube,
the optima of every shipped scenario and the cache keys that name them):

* :data:`FAST`: the paper kernel (:mod:`.paper`, :mod:`.paper_maps`,
  :mod:`.paper_adjoint`), the dense helpers both kernels call (:mod:`.common`) and the
  paper's copy of the fixed-point skeleton (:mod:`.fixed_point`). numpy's error model (no
  Python exception check on each division) and the fast-math flags that let LLVM
  reassociate and fuse the small reductions (never 'nnan'/'ninf': the non-finite checks
  stay exact). Results move at the 1e-15 level, far below the solver's tolerance. And
  no reference counting (numba's ``_nrt=False``): these functions allocate nothing (every
  buffer comes from numpy in the caller, which holds it for the call), yet each array
  view, tuple item and call argument cost an atomic ``NRT_incref``/``NRT_decref`` pair:
  35-37 % of the Fig. 2 slices' samples (``perf record``), more than the LU solves.
  Without it the slices take 30 % less CPU (11 slices at D = 1: 1.60 s against 2.31 s),
  every number bit for bit; an allocation added to one of these functions fails to
  compile ("NRT required but not enabled").
* :data:`PLAIN`: the general kernel's entry points (:mod:`.general`,
  :mod:`.general_adjoint`), which allocate its buffers: numba's defaults.
* :data:`LEAN`: PLAIN without reference counting, for the general kernel's functions
  that allocate nothing (its maps, its copy of the skeleton and its point loop, fed the
  buffers by the counted entry point; lists of arrays stacked in one buffer each, since
  reading a list needs the runtime). No arithmetic changes: every number bit for bit;
  realistic.yaml's 63 sweep slices take 19 % less CPU (3.76 s against 4.62 s).

Why not one set (measured on a bursty cube: the paper's scenario with
``attack: {model: bursty, correlation: 0.5}``, D = 0, 1, 2, alpha step 0.1, p and q step
0.05, 14553 cells): the general kernel's own functions compiled with FAST move 6489
cells (by up to 4.2e-15 relative); the dense LU of :mod:`.common` compiled with PLAIN
moves 4173 (up to 2.4e-13). Under FAST LLVM fuses the LU's multiply-adds and vectorises
its back substitution in a reassociated order that no plain copy reproduces. So the
helpers of :mod:`.common` have one compiled copy, FAST, called by both kernels; the rest
of them are flag-neutral for these numbers (copies and zeros do no arithmetic;
``posdef_above`` and ``newton_step`` compiled with PLAIN moved no cell of that cube).
"""
from __future__ import annotations

#: The paper kernel's set (see the module docstring).
FAST = dict(cache=True, error_model="numpy", fastmath={"reassoc", "contract", "nsz", "arcp"},
            _nrt=False)
#: The general kernel's set: numba's defaults, cached on disk.
PLAIN = dict(cache=True)
#: The general kernel's functions that allocate nothing: PLAIN without reference counting.
LEAN = dict(PLAIN, _nrt=False)


def inner(flags: dict) -> dict:
    """``flags`` for a helper called only from compiled code: no CPython wrapper to
    compile (boxing code for tuples of arrays is a good part of the compile time)."""
    return dict(flags, no_cpython_wrapper=True)


def inline(flags: dict) -> dict:
    """``flags`` for the tiniest helpers, inlined by numba (no call, and the reference
    counting of their array arguments pruned with it)."""
    return dict(inner(flags), inline="always")
