"""The game between the UAV's policy and a strategic jammer, in both orders, at one D.

The jammer chooses its law s = (alpha, c) in a box: a stationary jam rate alpha in
[0, budget] and, for the bursty family, a burst correlation c in [low, high] (the
Bernoulli family has c = 0). It maximises the payoff U(x, s) = J_est(x; s) - cost alpha
(eq. 22; cost 0 without a price per jammed step); the UAV's policy x = (p, q) minimises
it (the cost term does not depend on x, so the UAV minimises J). Two orders:

* the policy leads (it is learned, the jammer best-responds):
  V_lead = min_x max_s U(x, s), by exchange: min over x of the max over a finite set S
  of jammer laws (a pattern search from a grid), then the best response to that x
  added to S, until it no longer raises the value;
* the jammer leads (the UAV learns it and best-responds):
  V_follow = max_s min_x U(x, s) = max_s J*(s) - cost alpha, ascending with the envelope
  gradient dJ*/ds = dJ/ds at x*(s).

V_follow <= V_lead always; equal (within SADDLE_RTOL) is a saddle point, else the gap is
the price of being learned. Every best response ascends on the exact dJ/dalpha and dJ/dc
(:mod:`securetrack_cli.bound.gradient`) from the best of a small grid of the jammer's box
and is certified: on an edge the one-sided derivative points outward (or is 0), inside it
vanishes and the second derivative (a central difference of the exact first) is <= 0.

Pure functions of an :class:`Oracle` (J, its jammer derivatives and the UAV's optimum as
functions of s); :class:`BoundOracle` is the one that asks the bound.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Protocol, Sequence

import numpy as np

from ..model.system import System
from .search import pattern_search

#: Bumped whenever the game's numbers could change for the same inputs.
GAME_VERSION = "1"
#: V_lead and V_follow closer than this (relative) are a saddle point.
SADDLE_RTOL = 1e-6
#: The best responses' starting grids: this many rates alpha and correlations c.
ALPHA_STARTS = 5
CORRELATION_STARTS = 3
#: The follower's start grid (each point costs the UAV's optimum): rates x correlations.
FOLLOWER_ALPHAS = 3
FOLLOWER_CORRELATIONS = 2
#: The leader's start grid: this many p and q values (p = q = 0 left out).
POLICY_STARTS = 11
#: The exchange stops when the best response raises the value by less than this (relative).
EXCHANGE_RTOL = 1e-9
MAX_EXCHANGES = 8
#: A certificate's tolerance on a derivative, relative to 1 + |U|.
CERT_RTOL = 1e-6
#: Half-width (share of the box) of the bracket around an interior ascent's end.
ROOT_BRACKET = 1e-3
#: Step of the central difference of the exact derivative (the second-order sign).
CURVATURE_STEP = 1e-4
#: Values closer than this (relative) are a tie, and a step must gain more to be taken.
TIE_RTOL = 1e-10
#: The map of J at the leader policy over the jammer's box: alphas x correlations.
MAP_ALPHAS = 11
MAP_CORRELATIONS = 6


@dataclass(frozen=True)
class Family:
    """The jammer's choices: alpha in [0, budget], c in ``correlation`` (low, high)
    ((0, 0) for the Bernoulli family), payoff J - cost alpha."""

    budget: float
    bursty: bool = False
    correlation: tuple[float, float] = (0.0, 0.0)
    cost: float = 0.0

    def __post_init__(self) -> None:
        low, high = self.correlation
        if not (0.0 <= self.budget <= 1.0 and 0.0 <= low <= high < 1.0):
            raise ValueError(f"family: budget {self.budget}, correlation {self.correlation}")
        if not self.bursty and high > 0.0:
            raise ValueError("family: the Bernoulli family has no correlation")

    @property
    def low(self) -> np.ndarray:
        return np.array([0.0, self.correlation[0]])

    @property
    def high(self) -> np.ndarray:
        return np.array([self.budget, self.correlation[1]])

    def payoff(self, j, alpha):
        return j - self.cost * alpha


class Oracle(Protocol):
    """What the game asks of the bound at one D: ``j(x (K, 2), s (2,)) -> J (K,)``,
    ``grad(x (2,), s) -> (J, dJ/dalpha, dJ/dc)``, ``optimum(s, iid) -> (x* (2,), J*)``
    (with ``iid``, under i.i.d. jamming at rate s[0] whatever the family)."""

    def j(self, x: np.ndarray, s: np.ndarray) -> np.ndarray: ...
    def grad(self, x: np.ndarray, s: np.ndarray) -> tuple[float, float, float]: ...
    def optimum(self, s: np.ndarray, iid: bool = False) -> tuple[np.ndarray, float]: ...


@dataclass(frozen=True)
class BestResponse:
    """The jammer's best response s (2,) = (alpha, c) to one policy: its payoff U, the
    exact derivatives dU/ds (2,) there, the second derivatives (2,) (NaN on an edge or a
    fixed coordinate) and whether the certificate holds."""

    s: np.ndarray
    U: float
    derivative: np.ndarray
    curvature: np.ndarray
    certified: bool


def _first_best(values: np.ndarray, largest: bool) -> int:
    """The first index whose value is within TIE_RTOL of the best: a tie at round-off
    keeps the earlier (preferred) candidate."""
    v = np.where(np.isnan(values), -np.inf if largest else np.inf, values)
    v = v if largest else -v
    best = float(np.max(v))
    if not np.isfinite(best):
        return int(np.argmax(v))
    return int(np.flatnonzero(v >= best - TIE_RTOL * (1.0 + abs(best)))[0])


def _grid(fam: Family, n_alpha: int = ALPHA_STARTS, n_corr: int = CORRELATION_STARTS
          ) -> np.ndarray:
    """The jammer's start grid, from the top of its box down: a tie (J flat in alpha,
    as for a policy that never uses the jammed sensor) goes to the whole budget."""
    alphas = np.linspace(fam.budget, 0.0, n_alpha if fam.budget > 0 else 1)
    lo, hi = fam.correlation
    cs = np.linspace(hi, lo, n_corr if hi > lo else 1)
    return np.array([(a, c) for a in alphas for c in cs])


def _ascend(value_grad: Callable, fam: Family, s, v, g, max_steps: int):
    """Projected ascent in the jammer's box from s (value v, gradient g (2,)), step halved
    until the value rises and doubled after each rise: (s, v, g)."""
    lo, hi = fam.low, fam.high
    free = hi > lo
    t = 0.25
    for _ in range(max_steps):
        d = np.where(free, g, 0.0)
        d = np.where(((s <= lo) & (d < 0)) | ((s >= hi) & (d > 0)), 0.0, d)
        u = d * (hi - lo)
        if not np.all(np.isfinite(u)) or np.max(np.abs(u)) <= 1e-12 * (1.0 + abs(v)):
            break
        u = u / np.max(np.abs(u))
        while t > 1e-10:
            sn = np.clip(s + t * u * (hi - lo), lo, hi)
            vn, gn = value_grad(sn)
            if np.isfinite(vn) and vn > v + TIE_RTOL * (1.0 + abs(v)):
                s, v, g = sn, vn, gn
                t = min(1.0, 2.0 * t)
                break
            t /= 2.0
        else:
            break
    return s, v, g


def _payoff_grad(oracle: Oracle, fam: Family, x: np.ndarray) -> Callable:
    def vg(s):
        j, da, dc = oracle.grad(x, s)
        return fam.payoff(j, s[0]), np.array([da - fam.cost, dc if fam.bursty else 0.0])
    return vg


def best_response(oracle: Oracle, fam: Family, x: np.ndarray,
                  max_steps: int = 60) -> BestResponse:
    """The jammer's best response to policy x (2,): the best of a grid of its box, then
    the projected ascent on the exact derivatives, certified (module docstring)."""
    x = np.asarray(x, float)
    grid = _grid(fam)
    vals = np.array([fam.payoff(oracle.j(x[None], s)[0], s[0]) for s in grid])
    s = grid[_first_best(vals, largest=True)]
    vg = _payoff_grad(oracle, fam, x)
    v, g = vg(s)
    if not np.isfinite(v):
        return BestResponse(s, float(v), np.full(2, np.nan), np.full(2, np.nan), False)
    s, v, g = _ascend(vg, fam, s, v, g, max_steps)
    s, v, g = _interior_roots(vg, fam, s, v, g)
    curv, ok = certify(vg, fam, s, v, g)
    return BestResponse(s, float(v), g, curv, ok)


def _interior_roots(vg: Callable, fam: Family, s, v, g, sweeps: int = 3):
    """An ascent's end inside the box made a root: each interior coordinate's derivative
    bracketed around it (+ below, - above) and solved for 0 (Brent), coordinate by
    coordinate, a few sweeps; kept if the payoff did not fall (the ascent alone stops
    about sqrt(TIE_RTOL) from an interior maximum)."""
    from scipy.optimize import brentq

    lo, hi = fam.low, fam.high
    best = (s, v, g)
    for _ in range(sweeps):
        moved = False
        for k in range(2):
            if not lo[k] < s[k] < hi[k]:
                continue
            h = ROOT_BRACKET * (hi[k] - lo[k])
            a, b = max(lo[k], s[k] - h), min(hi[k], s[k] + h)

            def d(t, k=k):
                e = s.copy()
                e[k] = t
                return float(vg(e)[1][k])

            da, db = d(a), d(b)
            if not (np.isfinite(da) and np.isfinite(db) and da > 0 > db):
                continue
            s = s.copy()
            s[k] = brentq(d, a, b, xtol=1e-14, rtol=4 * np.finfo(float).eps)
            moved = True
        if not moved:
            break
    if moved or s is not best[0]:
        v, g = vg(s)
        if np.isfinite(v) and v >= best[1] - TIE_RTOL * (1.0 + abs(best[1])):
            return s, v, g
    return best


def certify(vg: Callable, fam: Family, s: np.ndarray, v: float, g: np.ndarray
            ) -> tuple[np.ndarray, bool]:
    """(second derivatives (2,), holds) of a maximum s of the payoff in the jammer's box:
    on the upper edge dU >= 0, on the lower dU <= 0 (within CERT_RTOL (1 + |U|)); inside
    |dU| small and the central difference of dU <= 0."""
    lo, hi = fam.low, fam.high
    eps = CERT_RTOL * (1.0 + abs(v))
    curv = np.full(2, np.nan)
    ok = bool(np.all(np.isfinite(g)))
    for k in range(2):
        if hi[k] <= lo[k]:
            continue
        if s[k] >= hi[k]:
            ok &= bool(g[k] >= -eps)
        elif s[k] <= lo[k]:
            ok &= bool(g[k] <= eps)
        else:
            h = min(CURVATURE_STEP, s[k] - lo[k], hi[k] - s[k])
            e = np.zeros(2)
            e[k] = h
            curv[k] = (vg(s + e)[1][k] - vg(s - e)[1][k]) / (2.0 * h)
            ok &= bool(abs(g[k]) <= eps * 1e3 and curv[k] <= eps)
    return curv, ok


def _policy_grid() -> np.ndarray:
    v = np.linspace(0.0, 1.0, POLICY_STARTS)
    pts = np.array([(p, q) for p in v for q in v])
    return pts[pts.sum(axis=1) > 0]


def leader(oracle: Oracle, fam: Family, starts: Sequence[np.ndarray] = ()
           ) -> tuple[np.ndarray, BestResponse, int]:
    """The policy as leader: (x (2,), the jammer's best response to it, exchanges):
    V_lead = best_response.U (module docstring)."""
    laws = [fam.high.copy()]
    if fam.bursty and fam.high[1] > fam.low[1]:
        laws.append(np.array([fam.budget, fam.correlation[0]]))
    # the starts first: a tie (J flat in p once q = 0, say) keeps the start's policy
    grid = np.concatenate([np.atleast_2d(s) for s in starts] + [_policy_grid()])

    def f(xs):
        xs = np.atleast_2d(xs)
        u = np.stack([fam.payoff(oracle.j(xs, s), s[0]) for s in laws])
        u = np.where(np.isnan(u), np.inf, u)
        return np.max(u, axis=0)

    best = None
    for exchange in range(1, MAX_EXCHANGES + 1):
        fg = f(grid)
        i = _first_best(fg, largest=False)
        x, fx = pattern_search(f, grid[i], float(fg[i]), 0.05)
        if best is not None and f(best[0][None])[0] < fx:
            x, fx = best[0], float(f(best[0][None])[0])
        br = best_response(oracle, fam, x)
        if best is None or br.U < best[1].U:
            best = (x, br)
        if not np.isfinite(br.U) or br.U <= fx + EXCHANGE_RTOL * abs(fx) or \
                any(np.allclose(br.s, s, rtol=0, atol=1e-12) for s in laws):
            break
        laws.append(br.s)
        grid = np.concatenate([grid, x[None]])
    return best[0], best[1], exchange


def follower(oracle: Oracle, fam: Family, max_steps: int = 20
             ) -> tuple[np.ndarray, float, np.ndarray]:
    """The jammer as leader: (its law s (2,), V_follow, the UAV's best response x* (2,))."""
    cache: dict = {}

    def vg(s):
        key = tuple(np.round(s, 14))
        if key not in cache:
            x, jstar = oracle.optimum(s)
            if not np.isfinite(jstar):
                cache[key] = (float(jstar), np.full(2, np.nan), x)
            else:
                _, da, dc = oracle.grad(x, s)
                cache[key] = (fam.payoff(jstar, s[0]),
                              np.array([da - fam.cost, dc if fam.bursty else 0.0]), x)
        v, g, _ = cache[key]
        return v, g

    grid = _grid(fam, FOLLOWER_ALPHAS, FOLLOWER_CORRELATIONS)  # each point: one optimum
    vals = np.array([vg(s)[0] for s in grid])
    if np.any(np.isinf(vals) & (vals > 0)):  # the jammer can make every policy diverge
        s = grid[int(np.argmax(vals))]
        return s, float("inf"), cache[tuple(np.round(s, 14))][2]
    s = grid[_first_best(vals, largest=True)]
    v, g = vg(s)
    s, v, g = _ascend(vg, fam, s, v, g, max_steps)
    return s, float(v), cache[tuple(np.round(s, 14))][2]


@dataclass(frozen=True)
class GameResult:
    """The game at one (budget, D): the leader's policy and the jammer's certified best
    response to it (V_lead = its payoff), the follower's game (the jammer's law, the UAV's
    best response, V_follow), the saddle flag, the policy optimal for i.i.d. jamming at
    alpha = budget and the best jammer's payoff against it, and the map of J at the
    leader's policy over the jammer's box (alphas x correlations)."""

    V_lead: float
    policy: np.ndarray
    response: BestResponse
    exchanges: int
    V_follow: float
    follower_law: np.ndarray
    follower_policy: np.ndarray
    iid_policy: np.ndarray
    iid_response: BestResponse
    map_alpha: np.ndarray
    map_correlation: np.ndarray
    map_J: np.ndarray

    @property
    def saddle(self) -> bool:
        return bool(abs(self.V_lead - self.V_follow) <= SADDLE_RTOL * (1.0 + abs(self.V_lead)))

    @property
    def J_iid_policy(self) -> float:
        return self.iid_response.U

    def pack(self) -> np.ndarray:
        """One float array (a cache entry); :meth:`unpack` inverts it."""
        r, ri = self.response, self.iid_response
        head = np.concatenate([
            [self.V_lead], self.policy, r.s, [r.U], r.derivative, r.curvature,
            [float(r.certified), float(self.exchanges), self.V_follow], self.follower_law,
            self.follower_policy, self.iid_policy, ri.s, [ri.U], ri.derivative,
            ri.curvature, [float(ri.certified)],
            [self.map_alpha.size, self.map_correlation.size]])
        return np.concatenate([head, self.map_alpha, self.map_correlation,
                               self.map_J.ravel()])

    @classmethod
    def unpack(cls, v: np.ndarray) -> "GameResult":
        v = np.asarray(v, float)
        na, nc = int(v[HEAD - 2]), int(v[HEAD - 1])
        br = lambda o: BestResponse(v[o:o + 2].copy(), float(v[o + 2]), v[o + 3:o + 5].copy(),
                                    v[o + 5:o + 7].copy(), bool(v[o + 7]))
        tail = v[HEAD:]
        return cls(V_lead=float(v[0]), policy=v[1:3].copy(), response=br(3),
                   exchanges=int(v[11]), V_follow=float(v[12]), follower_law=v[13:15].copy(),
                   follower_policy=v[15:17].copy(), iid_policy=v[17:19].copy(),
                   iid_response=br(19), map_alpha=tail[:na].copy(),
                   map_correlation=tail[na:na + nc].copy(),
                   map_J=tail[na + nc:].reshape(na, nc).copy())

    @staticmethod
    def valid(v: np.ndarray) -> bool:
        """Whether ``v`` is a packed result (a cache entry of the right shape)."""
        if v.ndim != 1 or v.size < HEAD:
            return False
        na, nc = int(v[HEAD - 2]), int(v[HEAD - 1])
        return v.size == HEAD + na + nc + na * nc


#: Numbers before the map in :meth:`GameResult.pack`.
HEAD = 29


def payoff_map(oracle: Oracle, fam: Family, x: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """J at policy x over the jammer's box: (alphas (a,), correlations (c,), J (a, c))."""
    alphas = np.linspace(0.0, fam.budget, MAP_ALPHAS if fam.budget > 0 else 1)
    lo, hi = fam.correlation
    cs = np.linspace(lo, hi, MAP_CORRELATIONS if hi > lo else 1)
    x = np.asarray(x, float)[None]
    j = np.array([[oracle.j(x, np.array([a, c]))[0] for c in cs] for a in alphas])
    return alphas, cs, j


def solve_game(oracle: Oracle, fam: Family) -> GameResult:
    """The game at one D (module docstring)."""
    x_iid, _ = oracle.optimum(np.array([fam.budget, 0.0]), iid=True)  # the paper's policy
    s_f, v_f, x_f = follower(oracle, fam)
    x, br, exchanges = leader(oracle, fam, starts=[x_iid, x_f])
    iid = best_response(oracle, fam, x_iid)
    ma, mc, mj = payoff_map(oracle, fam, x)
    return GameResult(V_lead=br.U, policy=np.asarray(x, float), response=br,
                      exchanges=exchanges, V_follow=v_f, follower_law=np.asarray(s_f, float),
                      follower_policy=np.asarray(x_f, float), iid_policy=np.asarray(x_iid, float),
                      iid_response=iid, map_alpha=ma, map_correlation=mc, map_J=mj)


class BoundOracle:
    """The :class:`Oracle` of a two-sensor system at one D: its attack replaced by the
    jammer's law (Bernoulli at rate alpha, or bursty with correlation c); J by
    :func:`~securetrack_cli.bound.solve.j_est_points`, the derivatives by
    :mod:`~securetrack_cli.bound.gradient`, the UAV's optimum by a
    :class:`~securetrack_cli.policy.evaluator.PolicyEvaluator` (descent on the exact
    gradient where it is compiled, else the pattern search)."""

    def __init__(self, system, wait: int, bursty: bool, tol: float, max_iter: int):
        self.system, self.wait, self.bursty = system, int(wait), bool(bursty)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self._systems: dict = {}

    def at(self, s: np.ndarray, bursty: bool | None = None):
        """The system under law s (bursty unless ``bursty`` is False)."""
        bursty = self.bursty if bursty is None else bursty
        c = float(s[1]) if bursty else 0.0
        key = (bursty, c)
        if key not in self._systems:
            attack = replace(self.system.attack, model="bursty" if bursty else "bernoulli",
                             correlation=c)
            self._systems[key] = System(self.system.a, self.system.w, self.system.sensors,
                                        attack)
        return self._systems[key]

    def j(self, x: np.ndarray, s: np.ndarray) -> np.ndarray:
        from ..bound.solve import j_est_points

        x = np.atleast_2d(np.asarray(x, float))
        return np.asarray(j_est_points(self.at(s), self.wait, float(s[0]), x[:, 0], x[:, 1],
                                       self.tol, self.max_iter), float)

    def grad(self, x: np.ndarray, s: np.ndarray) -> tuple[float, float, float]:
        from ..bound.gradient import gradient_jammer, gradient_points
        from ..model.chain import policy_matrix

        if not self.bursty:
            g = gradient_points(self.at(s), float(x[0]), float(x[1]), alpha=float(s[0]),
                                wait=self.wait, max_iter=self.max_iter)
            return g.J, g.dalpha, 0.0
        g = gradient_jammer(self.at(s), policy_matrix(float(x[0]), float(x[1])),
                            alpha=float(s[0]), wait=self.wait, max_iter=self.max_iter)
        return g.J, g.dalpha, g.dcorrelation

    def optimum(self, s: np.ndarray, iid: bool = False) -> tuple[np.ndarray, float]:
        from ..bound.solve import capabilities
        from .evaluator import PolicyEvaluator

        system = self.at(s, bursty=False if iid else None)
        search = "gradient" if capabilities(system).compiled_derivatives else "pattern"
        o = PolicyEvaluator(system, 2, self.tol, self.max_iter, search).optimum(
            self.wait, float(s[0]))
        return np.asarray(o.x, float), float(o.J)
