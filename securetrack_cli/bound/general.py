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
    K = P.shape[0]
    unknown = list(f.unknown)
    n_src = max(len(t[2]) for t in f.terms)
    coef = np.zeros((K, len(f.terms), n_src))
    # flow from the unknowns into every folded wait mode (E of the module docstring)
    flow: dict[int, np.ndarray] = {}
    for k, d, entry, by_phase in f.chains:
        for i in by_phase[0]:
            flow[i] = P[:, unknown, i]
        for l in range(1, d):
            for i in by_phase[l]:
                flow[i] = sum(P[:, [src], i] * flow[src] for src in by_phase[l - 1])
    for t, (_, _, srcs, recipe) in enumerate(f.terms):
        if recipe[0] == "direct":
            coef[:, t, 0] = P[:, recipe[1], recipe[2]]
        else:
            w, j = recipe[1], recipe[2]
            full = P[:, [w], j] * flow[w]  # (K, u) over all unknowns
            coef[:, t, :len(srcs)] = full[:, list(srcs)]
    pis = pi[:, unknown].copy()
    pis[~(pis >= PI_TRANSIENT)] = 0.0
    ent = np.zeros((K, len(f.chains), len(unknown)))
    for c, (k, d, entry, _) in enumerate(f.chains):
        ent[:, c, :] = sum(P[:, unknown, i] for i in entry)
    return coef, pis, ent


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

    f = fold(system, wait)
    if state is None or state[0] != f.modes:
        state = chain_state(system, wait, alpha, policies)
    _, P, unique, pi = state
    coef, pis, ent = folded_weights(f, P, np.nan_to_num(pi))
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
    srcs = np.zeros((len(f.terms), coef.shape[2]), dtype=np.int64)
    for t, term in enumerate(f.terms):
        srcs[t, :len(term[2])] = term[2]
    ads, sds, grams, stot = _wait_constants(system.a, system.w, f.d_values, f.chains)
    iu0, iu1 = (np.ascontiguousarray(i, dtype=np.int64) for i in np.triu_indices(n))
    lam_w = float(np.linalg.eigvalsh(system.w)[0])
    c_ = np.ascontiguousarray
    return kernel.solve_points(
        c_(system.a, dtype=float), c_(system.w, dtype=float), cs, rs, bs,
        np.array(f.meas, dtype=np.int64), tgt, srcs, nsrc, dix, grp, c_(ads), c_(sds), c_(grams),
        c_(stot), c_(coef), c_(pis), c_(ent), c_(unique.reshape(-1) & np.isfinite(pi).all(-1)),
        c_(policies.reshape(policies.shape[0], -1), dtype=float),
        float(tol), int(max_iter), float(limit), float(margin), lam_w, iu0, iu1, gainless(f))


def warmup() -> None:
    """Compile (or load from the on-disk cache) the general kernel with the argument types
    :func:`solve_block` passes (one compiled variant)."""
    from ..model.system import Attack

    eye = np.eye(2)
    s = System.paper(eye, eye, eye, eye, 4 * eye)
    s = System(s.a, s.w, s.sensors, Attack("bursty", 0.5))
    solve_block(s, 1, 0.5, chain.policy_matrix(np.array([0.5]), np.array([0.5])), 1e-9, 100,
                1e12, 0.5)
