"""Eq. (22) for a general scenario: decoupling, folding the wait chains, the compiled solve.

A general scenario (:class:`securetrack_cli.scenario.System`: any linear plant, sensors
that read different states, always-on sensors, loss or noise jamming, Bernoulli or bursty,
N selectable sensors) gives the chain of :func:`chain.chain_modes` and, per mode, the
measurement (C_j, R_j) of :func:`chain.mode_measurement`. The bound is the fixed point of
eq. (22) over all those modes. Two exact reductions keep it small:

* decoupling (:func:`decouple`): the connected components of the coupling graph of A, W
  and every sensor's (C, R) are solved separately, and components equal up to a sign
  change of states are solved once (for the quadrotor: x-pitch, y-roll, z, yaw);
* folding (:func:`fold`): a sensor's wait modes measure nothing unless an always-on sensor
  reads the block, so their maps are linear; they are eliminated exactly (A^d, S_d), and
  only the measuring and jammed modes stay unknown, whatever the waits;
* in each policy evaluation the kernel also eliminates the unknowns without a gain
  (:func:`gainless`, e.g. a loss-jammed GPS) before its LU, and leaves the transient modes
  out.

For the paper's structure, :mod:`securetrack_cli.bound` uses the specialised kernel; this
module gives the same numbers there (tested) and handles everything else.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from ..model import chain
from .solve import connected_components
from ..model.system import Sensor, System

#: Stationary probabilities below this are treated as transient (as in :mod:`bound`).
PI_TRANSIENT = 1e-13


# --------------------------------------------------------------------------- decoupling


@dataclass(frozen=True, eq=False)
class Block:
    """One decoupled component: ``states`` of the full system, its sub-system, and how many
    equal components it stands for."""

    states: tuple[int, ...]
    system: System
    multiplicity: int = 1


def decouple(system: System) -> list[Block]:
    """Split the system into independent blocks from the sparsity of its matrices: states
    are coupled by A and W, a sensor row couples the states it reads, a sensor's noise
    couples its rows. Sign-equivalent blocks are merged (multiplicity)."""
    n = system.n_states
    offsets = np.cumsum([0] + [s.rows for s in system.sensors])
    links = [(i, j) for mat in (system.a, system.w) for i, j in zip(*np.nonzero(mat))]
    for s, off in zip(system.sensors, offsets):
        links += [(n + off + r, c) for r, c in zip(*np.nonzero(s.c))]
        links += [(n + off + r1, n + off + r2) for r1, r2 in zip(*np.nonzero(s.noise))]
    blocks: list[Block] = []
    for nodes in connected_components(n + int(offsets[-1]), links):
        states = tuple(i for i in nodes if i < n)
        if not states:  # rows reading nothing carry no information
            continue
        node_set = set(nodes)
        sensors = []
        for s, off in zip(system.sensors, offsets):
            rows = [r for r in range(s.rows) if n + int(off) + r in node_set]
            sensors.append(Sensor(s.name, s.c[np.ix_(rows, states)], s.noise[np.ix_(rows, rows)],
                                  jam=s.jam, always_on=s.always_on, wait=s.wait))
        sub = System(system.a[np.ix_(states, states)], system.w[np.ix_(states, states)],
                     tuple(sensors), system.attack)
        for k, other in enumerate(blocks):
            if _equivalent(sub, other.system):
                blocks[k] = Block(other.states, other.system, other.multiplicity + 1)
                break
        else:
            blocks.append(Block(states, sub))
    return blocks


def _same(u: np.ndarray, v: np.ndarray) -> bool:
    if u.shape != v.shape:
        return False
    scale = max(float(np.max(np.abs(u), initial=0.0)), float(np.max(np.abs(v), initial=0.0)))
    return bool(np.all(np.abs(u - v) <= 1e-13 * scale))


def _equivalent(x: System, y: System) -> bool:
    """True if y = x after flipping the signs of some states (and of sensor rows)."""
    n = x.n_states
    if y.n_states != n or n > 8 or any(s.rows != t.rows for s, t in zip(x.sensors, y.sensors)):
        return False
    for signs in product((1.0, -1.0), repeat=n):
        t = np.array(signs)
        tt = np.outer(t, t)
        if not (_same(x.a * tt, y.a) and _same(x.w * tt, y.w)):
            continue
        if all(_sensor_equivalent(s, u, t) for s, u in zip(x.sensors, y.sensors)):
            return True
    return False


def _sensor_equivalent(s: Sensor, u: Sensor, t: np.ndarray) -> bool:
    ct = s.c * t[None, :]
    rs = np.ones(s.rows)
    for row in range(s.rows):
        if _same(ct[row], u.c[row]):
            continue
        if _same(-ct[row], u.c[row]):
            rs[row] = -1.0
        else:
            return False
    return _same(s.noise * np.outer(rs, rs), u.noise)


# --------------------------------------------------------------------------- folding


@dataclass(frozen=True, eq=False)
class Folded:
    """The folded eq. (22) of one block for one wait: see :mod:`kernel_mjls`.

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
    before its LU (:func:`securetrack_cli.kernel_mjls._solve_reduced`)."""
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
    :func:`securetrack_cli.bound.j_est_policies`, not once per block."""
    modes = chain.chain_modes(system, wait)
    P = chain.general_transition_matrix(system, policies, alpha, wait, modes)
    unique = chain.unique_stationary(policies)
    return modes, P, unique, chain.stationary_from_matrix(P, unique)


def solve_block(system: System, wait: int, alpha: float, policies: np.ndarray, tol: float,
                max_iter: int, limit: float, margin: float, state: tuple | None = None
                ) -> np.ndarray:
    """J of one block at policies (K, N, N), shape (K,); +inf divergent, NaN not unique.
    ``state``: :func:`chain_state` of the whole system at these policies, if known."""
    from .kernels import general as kernel_mjls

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
    # terms fed by one folded wait mode share their gain (see kernel_mjls._evaluate)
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
    return kernel_mjls.solve_points(
        c_(system.a, dtype=float), c_(system.w, dtype=float), cs, rs, bs,
        np.array(f.meas, dtype=np.int64), tgt, srcs, nsrc, dix, grp, c_(ads), c_(sds), c_(grams),
        c_(stot), c_(coef), c_(pis), c_(ent), c_(unique.reshape(-1) & np.isfinite(pi).all(-1)),
        c_(policies.reshape(policies.shape[0], -1), dtype=float),
        float(tol), int(max_iter), float(limit), float(margin), lam_w, iu0, iu1, gainless(f))


#: What the CLI says before the general kernel compiles (measured from an empty numba cache:
#: 19 s of CPU after the paper kernel, whose small helpers it shares).
COMPILE_NOTICE = ("compiling the general-scenario solver once for this installation (about "
                  "20 s; later runs load it from numba's cache)...")


def ensure_compiled(notice=None) -> None:
    """Compile (or load) the general kernel now; ``notice(message)`` first if it must be
    compiled (its on-disk cache is missing)."""
    from .kernels import paper as kernel
    from .kernels import general as kernel_mjls

    if notice is not None and not kernel.is_cached(kernel_mjls.solve_points):
        notice(COMPILE_NOTICE)
    warmup()


def warmup() -> None:
    """Compile (or load from the on-disk cache) the general kernel before workers start."""
    from ..model.system import Attack

    eye = np.eye(2)
    s = System.paper(eye, eye, eye, eye, 4 * eye)
    s = System(s.a, s.w, s.sensors, Attack("bursty", 0.5))
    solve_block(s, 1, 0.5, chain.policy_matrix(np.array([0.5]), np.array([0.5])), 1e-9, 100,
                1e12, 0.5)
