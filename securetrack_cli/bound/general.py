"""Eq. (22) for a general system: folding the wait chains and the compiled solve of a block.

A general system (:class:`securetrack_cli.model.system.System`: any linear plant, sensors
that read different states, always-on sensors, loss or noise jamming, Bernoulli or bursty,
N selectable sensors) gives the chain of :func:`chain.chain_modes` and, per mode, the
measurement (C_j, R_j) of :func:`chain.mode_measurement`. The bound is the fixed point of
eq. (22) over all those modes. Beside the decoupling (:mod:`securetrack_cli.bound.decouple`),
two exact reductions keep it small:

* folding (:func:`fold`): a sensor's wait modes measure nothing unless an always-on sensor
  reads the block, so their maps are linear; they are eliminated exactly (A^d, S_d), and
  only the measuring and jammed modes stay unknown, whatever the waits;
* in each policy evaluation the kernel also eliminates the unknowns without a gain
  (:func:`gainless`, e.g. a loss-jammed GPS) before its LU, and leaves the transient modes
  out.

For the paper's structure :mod:`securetrack_cli.bound.solve` uses the specialised kernel
(:mod:`securetrack_cli.bound.paper`); this module gives the same numbers there (tested)
and handles everything else.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..model import chain
from ..model.system import System
from .limits import PI_TRANSIENT


# --------------------------------------------------------------------------- folding


@dataclass(frozen=True, eq=False)
class Folded:
    """The folded eq. (22) of one block for one wait: see :mod:`securetrack_cli.bound.kernels.general`.

    modes: every chain mode; unknown: indices of the modes kept; types: the distinct
    measurements (C, R) with ``meas`` the type of each unknown; terms: (target unknown,
    d, source unknowns, recipe) where recipe is ("direct", i, j) or ("fold", w, j, k);
    chains: per folded sensor k, (k, d_k, entry modes, [wait modes by phase]).
    """

    modes: tuple
    unknown: tuple[int, ...]
    types: tuple
    meas: tuple[int, ...]
    terms: tuple
    chains: tuple
    d_values: tuple[int, ...]


def fold(system: System, wait: int) -> Folded:
    """Choose the unknowns and the terms of eq. (22) for one block (structure only)."""
    modes = chain.chain_modes(system, wait)
    waits = system.waits(wait)
    meas_of = [chain.mode_measurement(system, md, wait) for md in modes]
    # a sensor's wait chain folds if none of its wait modes measures
    foldable = set()
    for k, d in enumerate(waits):
        idx = [i for i, md in enumerate(modes) if md.sensor == k and md.phase < d]
        if idx and all(meas_of[i][0].shape[0] == 0 for i in idx):
            foldable.update(idx)
    unknown = tuple(i for i in range(len(modes)) if i not in foldable)
    pos = {i: u for u, i in enumerate(unknown)}
    types: list = []
    meas = []
    for i in unknown:
        c, r = meas_of[i]
        for t, (c2, r2) in enumerate(types):
            if c.shape == c2.shape and np.array_equal(c, c2) and np.array_equal(r, r2):
                meas.append(t)
                break
        else:
            types.append((c, r))
            meas.append(len(types) - 1)
    # structure of the transitions from a generic point (every policy entry > 0)
    n_sel = len(waits)
    generic = chain.general_transition_matrix(
        system, np.full((n_sel, n_sel), 1.0 / n_sel), 0.37, wait, modes) > 0
    deciders = tuple(pos[i] for i, md in enumerate(modes)
                     if md.phase == waits[md.sensor])
    d_values = [0]
    terms = []
    for j in unknown:
        for i in np.flatnonzero(generic[:, j]):
            i = int(i)
            if i in pos:
                terms.append((pos[j], 0, (pos[i],), ("direct", i, j)))
            else:
                k, d = modes[i].sensor, waits[modes[i].sensor]
                if d not in d_values:
                    d_values.append(d)
                terms.append((pos[j], d_values.index(d), deciders, ("fold", i, j, k)))
    chains = []
    for k, d in enumerate(waits):
        idx = [i for i, md in enumerate(modes) if md.sensor == k and md.phase < d]
        if idx and idx[0] in foldable:
            by_phase = [[i for i in idx if modes[i].phase == l] for l in range(d)]
            chains.append((k, d, tuple(by_phase[0]), tuple(tuple(b) for b in by_phase)))
    return Folded(modes, unknown, tuple(types), tuple(meas), tuple(terms), tuple(chains),
                  tuple(d_values))


def gainless(f: Folded) -> np.ndarray:
    """(u,) True for the unknowns without a gain: they measure nothing and every term into
    them is direct (the jammed GPS of a loss-jammed chain, unless an always-on sensor reads
    the block). Their equations are linear in the others, so the kernel eliminates them
    before its LU (:func:`securetrack_cli.bound.kernels.general._solve_linear`)."""
    return np.array([f.types[f.meas[u]][0].shape[0] == 0
                     and all(t[3][0] == "direct" for t in f.terms if t[0] == u)
                     for u in range(len(f.unknown))], dtype=np.bool_)


def folded_weights(f: Folded, P: np.ndarray, pi: np.ndarray) -> tuple:
    """Per-point coefficients for the kernel from the full transition matrices P (K, m, m)
    and stationary distributions pi (K, m): (coef (K, T, S), pis (K, u), ent (K, nk, u))."""
    coef, ent = _flows(f, P)
    pis = pi[:, list(f.unknown)].copy()
    pis[~(pis >= PI_TRANSIENT)] = 0.0
    return coef, pis, ent


def _flows(f: Folded, P: np.ndarray) -> tuple:
    """(coef, ent) of :func:`folded_weights`: sums of products of P's entries, in P's
    dtype (a complex P gives their complex-step derivatives). Every term of one kind at
    once (:func:`_flow_layout`), each sum in the order of the chains' phases."""
    K = P.shape[0]
    unknown, n_src, direct, phases, folds, entries = _flow_layout(f)
    coef = np.zeros((K, len(f.terms), n_src), dtype=P.dtype)
    terms, rows, cols = direct
    coef[:, terms, 0] = P[:, rows, cols]
    # flow from the unknowns into every folded wait mode (E of the module docstring),
    # phase by phase: (K, modes of the phase, u)
    flows = []
    for cur, prev in phases:
        if prev is None:  # a chain's first phase
            flow = np.swapaxes(P[:, unknown][:, :, cur], 1, 2)
        else:
            flow = 0
            for k, src in enumerate(prev):
                flow = flow + P[:, src, cur][:, :, None] * flows[-1][:, k, None, :]
        flows.append(flow)
    if folds is not None:
        terms, phase, pos, rows, cols, srcs = folds
        full = P[:, rows, cols][:, :, None] * np.stack(
            [flows[ph][:, k] for ph, k in zip(phase, pos)], axis=1)
        coef[:, terms, :len(srcs)] = full[:, :, srcs]
    ent = np.zeros((K, len(f.chains), len(unknown)), dtype=P.dtype)
    for c, entry in enumerate(entries):
        ent[:, c, :] = sum(P[:, unknown, i] for i in entry)
    return coef, ent


@functools.lru_cache(maxsize=64)
def _flow_layout(f: Folded) -> tuple:
    """The index arrays of :func:`_flows` for one folded block: (unknown, the terms' most
    sources, the direct terms (term, row, col), the folded wait modes by phase across
    every chain ((modes, the modes of the phase before or None), ...), the fold terms
    (term, phase and position of their wait mode, row, col, sources) or None, each
    chain's entry modes)."""
    unknown = np.array(f.unknown, dtype=np.int64)
    n_src = max(len(t[2]) for t in f.terms)
    where: dict = {}
    phases = []
    for k, d, entry, by_phase in f.chains:
        for l in range(d):
            for k_, i in enumerate(by_phase[l]):
                where[i] = (len(phases), k_)
            phases.append((np.array(by_phase[l], dtype=np.int64),
                           tuple(by_phase[l - 1]) if l > 0 else None))
    direct = [(t, r[1], r[2]) for t, (_, _, _, r) in enumerate(f.terms) if r[0] == "direct"]
    fold = [(t, srcs, r) for t, (_, _, srcs, r) in enumerate(f.terms) if r[0] == "fold"]
    direct_arrays = tuple(np.array([d[i] for d in direct], dtype=np.int64) for i in range(3))
    folds = None
    if fold:
        srcs = fold[0][1]
        if any(s != srcs for _, s, _ in fold):
            raise ValueError("_flows: fold terms with different sources")
        folds = (np.array([t for t, _, _ in fold], dtype=np.int64),
                 [where[r[1]][0] for _, _, r in fold], [where[r[1]][1] for _, _, r in fold],
                 np.array([r[1] for _, _, r in fold], dtype=np.int64),
                 np.array([r[2] for _, _, r in fold], dtype=np.int64),
                 np.array(srcs, dtype=np.int64))
    entries = tuple(tuple(entry) for _, _, entry, _ in f.chains)
    return unknown, n_src, direct_arrays, tuple(phases), folds, entries


def zero_nan(x: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(x)``, returning x itself where every entry is finite (the usual
    case: a search's point has a unique stationary distribution)."""
    return x if np.isfinite(x).all() else np.nan_to_num(x)


#: Step of the complex-step derivatives of the folded weights (exact: no difference).
COMPLEX_STEP = 1e-20


def chain_derivatives(system: System, wait: int, alpha: float, policies: np.ndarray,
                      state: tuple, directions: np.ndarray | None = None) -> tuple:
    """(dP (K, D + 1, m, m), dpi (K, D + 1, m)): the chain's derivatives at policies
    (K, N, N) along ``directions`` (K, D, N, N) of the policy (rows summing to 0; None:
    d/dp, d/dq of two sensors), then along alpha (``state``: its :func:`chain_state`;
    the same for every block). P is affine in the policy and in alpha (eq. 5 and the jam
    chain), so dP = P(E) - P(0); dpi = pi dP Z with Z = (I - P + 1 pi')^-1, the
    fundamental matrix; NaN at points without a unique stationary distribution."""
    modes, P, unique, pi = state
    K, m = P.shape[0], P.shape[1]
    gtm = chain.general_transition_matrix
    n_sel = policies.shape[-1]
    zero = None
    if directions is None:
        memo = system.__dict__.setdefault("_general_dpolicy", {})  # not a field: eq, repr
        if (wait, alpha) not in memo:
            pols = np.array([[[0.0, 0.0], [0.0, 0.0]], [[-1.0, 1.0], [0.0, 0.0]],
                             [[0.0, 0.0], [1.0, -1.0]]])
            zero, e_p, e_q = gtm(system, pols, alpha, wait, modes)
            memo[(wait, alpha)] = np.stack([e_p - zero, e_q - zero])
        d_pol = np.broadcast_to(memo[(wait, alpha)], (K, 2, m, m))
    else:
        n_dir = directions.shape[1]
        memo = system.__dict__.setdefault("_general_zero_policy", {})  # not a field
        if (wait, alpha) not in memo:
            if len(memo) >= 256:
                memo.clear()
            memo[(wait, alpha)] = gtm(system, np.zeros((1, n_sel, n_sel)), alpha, wait, modes)
        zero = memo[(wait, alpha)]
        d_pol = (gtm(system, directions.reshape(-1, n_sel, n_sel), alpha, wait, modes)
                 - zero).reshape(K, n_dir, m, m)
    d_a = gtm(system, policies, 1.0, wait, modes) - gtm(system, policies, 0.0, wait, modes)
    dP = np.concatenate([d_pol, d_a[:, None]], axis=1)
    ok = unique & np.isfinite(pi).all(-1)
    pi0 = np.where(ok[:, None], zero_nan(pi), 1.0 / m)
    P0 = np.where(ok[:, None, None], P, 1.0 / m)
    Z = np.linalg.inv(np.eye(m) - P0 + pi0[:, None, :])
    dpi = np.einsum("km,ktmn,kno->kto", pi0, dP, Z)
    dpi[~ok] = np.nan
    return dP, dpi


def weight_derivatives(f: Folded, P: np.ndarray, dP: np.ndarray, dpi: np.ndarray) -> tuple:
    """d/dp, d/dq, d/dalpha of :func:`folded_weights` from those of the chain
    (:func:`chain_derivatives`): (dcoef (K, D, T, S), dpis (K, D, u), dent (K, D, nk, u)).
    coef and ent are sums of products of P's entries, so their derivatives are exact by
    a complex step along dP."""
    K, D, m = P.shape[0], dP.shape[1], P.shape[1]
    step = (P[:, None] + 1j * COMPLEX_STEP * dP).reshape(K * D, m, m)
    coef, ent = _flows(f, step)
    dcoef = coef.imag.reshape((K, D) + coef.shape[1:]) / COMPLEX_STEP
    dent = ent.imag.reshape((K, D) + ent.shape[1:]) / COMPLEX_STEP
    return dcoef, dpi[:, :, list(f.unknown)], dent


def _wait_constants(a: np.ndarray, w: np.ndarray, d_values, chains):
    """A^d, S_d for every d used by a term; gram_k = sum_{l=1..d_k} A^l' A^l and
    s_k = sum_{l=1..d_k} tr(S_l) for every folded chain."""
    n = a.shape[0]
    dmax = max([0] + list(d_values) + [c[1] for c in chains])
    powers, sums = [np.eye(n)], [np.zeros((n, n))]
    for _ in range(dmax):
        sums.append(sums[-1] + powers[-1] @ w @ powers[-1].T)
        powers.append(a @ powers[-1])
    ads = np.array([powers[d] for d in d_values])
    sds = np.array([sums[d] for d in d_values])
    grams = np.zeros((len(chains), n, n))
    stot = np.zeros(len(chains))
    for c, (_, d, _, _) in enumerate(chains):
        for l in range(1, d + 1):
            grams[c] += powers[l].T @ powers[l]
            stot[c] += np.trace(sums[l])
    return ads, sds, grams, stot


def chain_state(system: System, wait: int, alpha: float, policies: np.ndarray) -> tuple:
    """(modes, P (K, m, m), unique (K,), pi (K, m)) of the chain at policies (K, N, N).

    The same for every block of a system (a block's sensors keep their jam, always-on and
    wait flags, which alone shape the chain), so it is computed once per call of
    :func:`securetrack_cli.bound.solve.j_est_matrices`, not once per block."""
    modes = chain.chain_modes(system, wait)
    P = chain.general_transition_matrix(system, policies, alpha, wait, modes)
    unique = chain.unique_stationary(policies)
    return modes, P, unique, chain.stationary_from_matrix(P, unique)


def solve_block(system: System, wait: int, alpha: float, policies: np.ndarray, tol: float,
                max_iter: int, limit: float, margin: float, state: tuple | None = None
                ) -> np.ndarray:
    """J of one block at policies (K, N, N), shape (K,); +inf divergent, NaN not unique.
    ``state``: :func:`chain_state` of the whole system at these policies, if known."""
    from .kernels import general as kernel

    f, state, args = _kernel_arrays(system, wait, alpha, policies, state)
    none = np.zeros((0, 1, 1, 1)), np.zeros(0, dtype=np.bool_)
    return kernel.solve_points(*args[:20], float(tol), int(max_iter), float(limit),
                               float(margin), *args[20:], *none,
                               *history(len(f.unknown), system.n_states, policies))


def history(nu: int, n: int, policies: np.ndarray, work: dict | None = None) -> tuple:
    """(hist (3, u, n, n), hpos (3, N * N), count (1,)): the kernel's last certified
    solutions and their positions (:func:`~securetrack_cli.bound.kernels.general.solve_points`);
    fresh, or those ``work`` keeps (one caller, one (D, alpha) and block: each call then
    warm-starts from the last, as a search's points are close to each other)."""
    if work is not None and "history" in work:
        return work["history"]
    found = (np.zeros((3, nu, n, n)), np.zeros((3, policies[0].size)), np.zeros(1))
    if work is not None:
        work["history"] = found
    return found


def _kernel_arrays(system: System, wait: int, alpha: float, policies: np.ndarray,
                   state: tuple | None) -> tuple:
    """(folded system, chain state, the arrays of
    :func:`securetrack_cli.bound.kernels.general.solve_points` but its four numbers)."""
    f, const = _structure(system, int(wait))
    if state is None or state[0] != f.modes:
        state = chain_state(system, wait, alpha, policies)
    _, P, unique, pi = state
    coef, pis, ent = folded_weights(f, P, zero_nan(pi))
    (a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot, lam_w, iu0,
     iu1, gl) = const
    c_ = np.ascontiguousarray
    return f, state, (
        a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, grp, ads, sds, grams, stot, c_(coef),
        c_(pis), c_(ent), c_(unique.reshape(-1) & np.isfinite(pi).all(-1)),
        c_(policies.reshape(policies.shape[0], -1), dtype=float), lam_w, iu0, iu1, gl)


def _structure(system: System, wait: int) -> tuple:
    """(:func:`fold`, the kernel's arrays that do not depend on the policy or alpha) of
    one block and D, made once and kept on the block (a search evaluates one point at a
    time)."""
    memo = system.__dict__.setdefault("_general_structure", {})  # not a field: eq, repr
    if wait in memo:
        return memo[wait]
    f = fold(system, wait)
    n = system.n_states
    bmax = max([1] + [c.shape[0] for c, _ in f.types])
    cs = np.zeros((len(f.types), bmax, n))
    rs = np.zeros((len(f.types), bmax, bmax))
    bs = np.zeros(len(f.types), dtype=np.int64)
    for t, (c, r) in enumerate(f.types):
        b = c.shape[0]
        cs[t, :b], rs[t, :b, :b], bs[t] = c, r, b
    tgt = np.array([t[0] for t in f.terms], dtype=np.int64)
    dix = np.array([t[1] for t in f.terms], dtype=np.int64)
    nsrc = np.array([len(t[2]) for t in f.terms], dtype=np.int64)
    # terms fed by one folded wait mode share their gain (see kernels.general._evaluate)
    waits_used = sorted({t[3][1] for t in f.terms if t[3][0] == "fold"})
    grp = np.array([waits_used.index(t[3][1]) if t[3][0] == "fold" else -1
                    for t in f.terms], dtype=np.int64)
    srcs = np.zeros((len(f.terms), max(len(t[2]) for t in f.terms)), dtype=np.int64)
    for t, term in enumerate(f.terms):
        srcs[t, :len(term[2])] = term[2]
    ads, sds, grams, stot = _wait_constants(system.a, system.w, f.d_values, f.chains)
    iu0, iu1 = (np.ascontiguousarray(i, dtype=np.int64) for i in np.triu_indices(n))
    lam_w = float(np.linalg.eigvalsh(system.w)[0])
    c_ = np.ascontiguousarray
    memo[wait] = f, (c_(system.a, dtype=float), c_(system.w, dtype=float), cs, rs, bs,
                     np.array(f.meas, dtype=np.int64), tgt, srcs, nsrc, dix, grp, c_(ads),
                     c_(sds), c_(grams), c_(stot), lam_w, iu0, iu1, gainless(f))
    return memo[wait]


#: A transient unknown whose stationary probability moves by less than this along a
#: direction stays transient (its derivative there is 0).
DPI_ZERO = 1e-14


def gradient_block(system: System, wait: int, alpha: float, policies: np.ndarray,
                   tol: float, max_iter: int, limit: float, margin: float,
                   state: tuple | None = None, dchain: tuple | None = None,
                   work: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J (K,) and (K, D + 1) its derivatives of one block at policies (K, N, N) along the
    directions of ``dchain`` (:func:`chain_derivatives`; default: two sensors' d/dp,
    d/dq, d/dalpha): the general kernel's solve, then its compiled adjoint
    (:mod:`securetrack_cli.bound.kernels.general_adjoint`) on the derivatives of the
    folded weights (:func:`weight_derivatives`). NaN derivatives where not computed: J
    not finite, and along a direction that makes a transient unknown recurrent.
    ``state``: :func:`chain_state` of the whole system at these policies, if known;
    ``work``: a dict one caller keeps across calls at one (D, alpha) (:func:`history`)."""
    from .kernels import general as kernel
    from .kernels.general_adjoint import adjoint_points

    f, state, args = _kernel_arrays(system, wait, alpha, policies, state)
    K, nu, n = policies.shape[0], len(f.unknown), system.n_states
    zs, stored = np.zeros((K, nu, n, n)), np.zeros(K, dtype=np.bool_)
    j = kernel.solve_points(*args[:20], float(tol), int(max_iter), float(limit), float(margin),
                            *args[20:], zs, stored, *history(nu, n, policies, work))
    if dchain is None:
        dchain = chain_derivatives(system, wait, alpha, policies, state)
    dcoef, dpis, dent = weight_derivatives(f, state[1], *dchain)
    stored &= np.all(np.isfinite(dpis), axis=(1, 2))
    grads = np.empty((K, dchain[0].shape[1]))
    (a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, _, ads, sds, grams, stot, coef, pis,
     ent) = args[:18]
    c_ = np.ascontiguousarray
    adjoint_points(zs, stored, a, w, cs, rs, bs, meas, tgt, srcs, nsrc, dix, ads, sds, grams,
                   stot, coef, pis, ent, c_(dcoef), c_(zero_nan(dpis)), c_(dent),
                   args[21], args[22], DPI_ZERO, grads)
    return j, grads


def warmup() -> None:
    """Compile (or load from the on-disk cache) the general kernel with the argument types
    :func:`solve_block` passes (one compiled variant)."""
    from ..model.system import Attack

    eye = np.eye(2)
    s = System.paper(eye, eye, eye, eye, 4 * eye)
    s = System(s.a, s.w, s.sensors, Attack("bursty", 0.5))
    solve_block(s, 1, 0.5, chain.policy_matrix(np.array([0.5]), np.array([0.5])), 1e-9, 100,
                1e12, 0.5)


def warmup_adjoint() -> None:
    """Compile (or load) the general kernel's adjoint
    (:func:`~securetrack_cli.bound.kernels.general_adjoint.adjoint_points`) with the
    argument types :func:`gradient_block` passes."""
    from ..model.system import Attack

    eye = np.eye(2)
    s = System.paper(eye, eye, eye, eye, 4 * eye)
    s = System(s.a, s.w, s.sensors, Attack("bursty", 0.5))
    gradient_block(s, 1, 0.5, chain.policy_matrix(np.array([0.5]), np.array([0.5])), 1e-9,
                   100, 1e12, 0.5)
