"""The regime of an optimal policy and the alpha where it changes.

One regime code, the one stored in result files: the bit mask sum 2^i over the selectable
sensors i the policy uses (stationary share of time > USAGE_ATOL), plus 2^N when the policy
is a deterministic cycle over two or more sensors; 0 when no policy has a finite bound.
For two sensors: 1 all-S1 (p* = 0, the paper's all-GPS), 2 all-S2 (q* = 0, all-camera),
3 mixed, 7 periodic (p* = q* = 1).

A boundary is located by bisection on the regime (:func:`locate_boundary`), each midpoint
optimized afresh (:func:`bisect_boundary`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..model.naming import PAPER_NAMES, Names

from .evaluator import PolicyEvaluator
from .search import SliceOptimum

#: A sensor is "used" if its stationary share of time exceeds this.
USAGE_ATOL = 1e-9
#: Alpha resolution of the regime boundaries.
ALPHA_XTOL = 1e-6
#: Bisection (and the caller's ``bracket``) never goes on past this many steps.
MAX_BISECTIONS = 60


def sensor_usage(policy: np.ndarray, waits: Sequence[int]) -> np.ndarray:
    """Stationary share of time on each sensor, its waits included, (..., N, N) -> (..., N).

    nu = the stationary distribution of the switching chain P (the sequence of selected
    sensors); a selection of sensor j occupies 1 + waits[j] samples, so the share is
    nu_j (1 + w_j) / sum_k nu_k (1 + w_k). For N = 2: GPS q / (q + (D + 1) p). NaN where
    P has no unique stationary distribution (e.g. p = q = 0).
    """
    policy = np.asarray(policy, dtype=float)
    n = policy.shape[-1]
    dwell = 1.0 + np.asarray(waits, dtype=float)
    flat = policy.reshape(-1, n, n)
    out = np.full((len(flat), n), np.nan)
    for k, p in enumerate(flat):
        if not np.all(np.isfinite(p)):
            continue
        a = p.T - np.eye(n)
        if np.linalg.matrix_rank(a, tol=1e-12) != n - 1:
            continue
        lhs = np.vstack([a, np.ones((1, n))])
        rhs = np.zeros(n + 1)
        rhs[-1] = 1.0
        nu = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        nu = np.clip(nu, 0.0, None)
        share = nu * dwell
        out[k] = share / share.sum()
    return out.reshape(policy.shape[:-1])


#: Regime code of "no finite J" (no optimum).
REGIME_NONE = 0


def regime_code(policy: np.ndarray, usage: np.ndarray, j_star: float) -> int:
    """Class of an optimal policy: the bit mask sum 2^i over the sensors i used (share of
    time > USAGE_ATOL), plus 2^N when the policy is a deterministic cycle over >= 2 sensors
    (every used sensor's row of P is a unit vector: p = q = 1 for N = 2); 0 if J* = +inf.
    For N = 2: 1 all-GPS (p* = 0), 2 all-camera (q* = 0), 3 mixed, 7 periodic."""
    if not np.isfinite(j_star):
        return REGIME_NONE
    policy = np.asarray(policy, float)
    n = policy.shape[-1]
    used = np.asarray(usage, float) > USAGE_ATOL
    code = int(sum(1 << i for i in range(n) if used[i]))
    if used.sum() >= 2:
        rows = policy[used]
        if np.all(np.isclose(rows, 0.0, atol=1e-12) | np.isclose(rows, 1.0, atol=1e-12)):
            code += 1 << n
    return code


def regime_names(n: int, words: Names = PAPER_NAMES) -> dict[int, str]:
    """Human names of the regime codes that can occur for N sensors (see :func:`regime_code`),
    for two in the sensors' ``words`` (the paper's: all-GPS, all-camera)."""
    names = {REGIME_NONE: "none (J = +inf everywhere)"}
    for mask in range(1, 1 << n):
        used = [i for i in range(n) if mask >> i & 1]
        if n == 2:
            names[mask] = words.regime_names()[mask]
        else:
            names[mask] = ("only S" if len(used) == 1 else "S") + \
                "+S".join(str(i + 1) for i in used)
        if len(used) >= 2:
            names[mask + (1 << n)] = ("periodic (p* = q* = 1)" if n == 2 else
                                      names[mask] + ", deterministic cycle")
    return names


def sweep_regimes(p_star: np.ndarray, q_star: np.ndarray, atol: float = 1e-12) -> np.ndarray:
    """The regime code (:func:`regime_code`) of each optimum (p*, q*) of a two-sensor
    sweep, shape of ``p_star``: NaN -> 0 none; p* = 0 -> 1 (only S1); q* = 0 -> 2 (only S2);
    p* = q* = 1 -> 7 periodic; anything else 3 mixed (within ``atol``)."""
    p_star = np.asarray(p_star, dtype=float)
    q_star = np.asarray(q_star, dtype=float)
    if p_star.shape != q_star.shape:
        raise ValueError(f"p_star {p_star.shape} and q_star {q_star.shape} differ in shape")
    codes = np.full(p_star.shape, 3, dtype=np.int64)
    zero_p = np.isclose(p_star, 0.0, rtol=0, atol=atol)
    zero_q = np.isclose(q_star, 0.0, rtol=0, atol=atol)
    ones = np.isclose(p_star, 1.0, rtol=0, atol=atol) & np.isclose(q_star, 1.0, rtol=0, atol=atol)
    codes[ones] = 3 + (1 << 2)
    codes[zero_q] = 2
    codes[zero_p] = 1
    codes[np.isnan(p_star) | np.isnan(q_star)] = REGIME_NONE
    return codes


def regime_of(opt: SliceOptimum, waits: np.ndarray) -> int:
    """Regime code of an optimum."""
    usage = sensor_usage(opt.policy, waits)
    return regime_code(opt.policy, usage, opt.J)


@dataclass(frozen=True)
class Boundary:
    """A change of the optimal policy's regime between alpha_lo and alpha_hi (width <=
    ALPHA_XTOL): ``regime_lo`` at alpha_lo, ``regime_hi`` at alpha_hi; x_lo, x_hi (d,) and
    J_lo, J_hi: the optima there. ``method``: 'bisection' (alpha is the bracket's middle),
    or 'derivative' / 'crossing' (:mod:`securetrack_cli.policy.exact`: alpha is ``root``,
    certified by the regimes at alpha_lo, alpha_hi)."""

    wait: int
    alpha_lo: float
    alpha_hi: float
    regime_lo: int
    regime_hi: int
    x_lo: np.ndarray
    x_hi: np.ndarray
    J_lo: float
    J_hi: float
    root: float = float("nan")
    method: str = "bisection"

    @property
    def alpha(self) -> float:
        if np.isfinite(self.root):
            return self.root
        return 0.5 * (self.alpha_lo + self.alpha_hi)

    def pack(self) -> np.ndarray:
        return np.concatenate([[self.wait, self.alpha_lo, self.alpha_hi, self.regime_lo,
                                self.regime_hi, self.J_lo, self.J_hi], self.x_lo, self.x_hi])

    @classmethod
    def unpack(cls, v: np.ndarray, d: int) -> "Boundary":
        v = np.asarray(v, float)
        return cls(int(v[0]), float(v[1]), float(v[2]), int(v[3]), int(v[4]), v[7:7 + d],
                   v[7 + d:7 + 2 * d], float(v[5]), float(v[6]))


def locate_boundary(regime_of: Callable[[float], int], lo: float, hi: float, regime_lo: int,
                    regime_hi: int, xtol: float = ALPHA_XTOL) -> tuple[float, float, int, int]:
    """Bisection on the regime: (lo, hi, regime at lo, regime at hi) with hi - lo <= xtol.

    ``regime_of(alpha)`` is the regime of the optimum at alpha; the regimes at lo and hi
    differ. A third regime found in between becomes the new ``hi`` end (the first change
    above lo is located).
    """
    if regime_lo == regime_hi:
        raise ValueError("locate_boundary: the regimes at both ends are equal")
    for _ in range(MAX_BISECTIONS):
        if hi - lo <= xtol:
            break
        mid = 0.5 * (lo + hi)
        c = regime_of(mid)
        if c == regime_lo:
            lo = mid
        else:
            hi, regime_hi = mid, c
    return lo, hi, regime_lo, regime_hi


def regime_changes(codes: np.ndarray) -> list[int]:
    """Indices k with codes[k] != codes[k + 1] (1-D)."""
    codes = np.asarray(codes)
    return [int(k) for k in np.flatnonzero(codes[1:] != codes[:-1])]


def bisect_boundary(ev: PolicyEvaluator, waits: np.ndarray, wait: int, lo: float, hi: float,
                    x_lo: np.ndarray, x_hi: np.ndarray, regime_lo: int, regime_hi: int,
                    j_lo: float = np.nan, j_hi: float = np.nan,
                    samples: list | None = None, xtol: float = ALPHA_XTOL,
                    own_starts: bool = True) -> list[Boundary]:
    """Every regime change between alpha = lo and hi (optima x_lo, x_hi; regimes regime_lo,
    regime_hi), each located by bisection to ``xtol`` (:class:`Boundary` rows, lowest
    first).

    The first change above lo is located; if the regime found just above it is not yet
    regime_hi, the search goes on from there to hi, and so on (a regime that appears and
    vanishes again between two bisection points is not seen). The optimum at each
    midpoint starts from the own coarse grid (without ``own_starts``: not) and the optima
    at both current ends; each is appended to ``samples`` (if given) as (alpha, J*,
    regime, x*).
    """
    found: list[Boundary] = []
    left = (np.asarray(x_lo, float), float(j_lo))
    right = (np.asarray(x_hi, float), float(j_hi))
    while len(found) < 8:
        ends = {"lo": left, "hi": right}

        def at(a: float) -> int:
            opt = ev.optimum(wait, a, extra=[ends["lo"][0], ends["hi"][0]],
                             own_starts=own_starts)
            code = regime_of(opt, waits)
            ends["lo" if code == regime_lo else "hi"] = (opt.x, opt.J)
            if samples is not None:
                samples.append((a, opt.J, code, opt.x))
            return code

        a_lo, a_hi, r_lo, r_hi = locate_boundary(at, lo, hi, regime_lo, regime_hi, xtol)
        (xl, jl), (xh, jh) = ends["lo"], ends["hi"]
        found.append(Boundary(int(wait), a_lo, a_hi, r_lo, r_hi, xl, xh, float(jl), float(jh)))
        if r_hi == regime_hi:
            break
        lo, regime_lo, left = a_hi, r_hi, ends["hi"]
    return found
