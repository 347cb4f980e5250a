"""The steady-state upper bound on the Kalman error covariance (paper eqs. 20-24).

The bound is the fixed point of eq. (22),

    pi_j Pibar_j = sum_i p_ij pi_i g_j(Pibar_i),           j = 1..m,

with g_j the Riccati map of eq. (21). It is solved for Y_j = pi_j Pibar_j, so transient
modes (pi_j = 0) need no division: pi_i g_j(Y_i / pi_i) is the perspective
h_j(Y_i, pi_i) = A Y_i A' + pi_i W - A Y_i C_j' (C_j Y_i C_j' + pi_i R_j)^-1 C_j Y_i A'.
J_est(p, q) = tr(sum_j Y_j) = tr(Pibar(p, q)).

Solver (production path, :func:`j_est_points`):

* decoupling: the problem is split into the connected components of the coupling graph
  of (A, W, C, V1, V2), found from the matrices themselves; equal components (up to a
  sign change of states, e.g. the x-pitch and y-roll blocks of the quadrotor) are solved
  once. A problem that does not decouple is solved whole.
* folding: the D camera-wait modes receive nothing, so their maps are linear and fold
  into A^D; only Y_1, Y_2 and Y_m remain unknown, for every D.
* policy iteration (Newton's method for this concave monotone map): h_j is the minimum
  over gains K of (A - K C) Y (A - K C)' + pi (W + K R K'). For fixed gains eq. (22) is
  a linear (coupled Stein) equation; its solution is positive definite *iff* the gains
  stabilise the jump system, which certifies the fixed point exists. From there each
  gain update decreases the iterate monotonically to the fixed point, quadratically.
  Stabilising gains are taken from the previous grid point's solution (warm start) or
  from plain value iteration Y <- F(Y) started at 0.
* divergence: value iteration from 0 increases monotonically to the fixed point if it
  exists. A point is +inf when no stabilising gains are found and the iterate exceeds
  DIVERGENCE_RATIO * tr(W), or when ``max_iter`` value iterations do not certify it,
  or (immediately) when no recurrent mode measures and A is not Schur.

The per-point work runs in a compiled kernel (:mod:`securetrack_cli.kernel`).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from ..model.system import System


#: Value-iteration bound beyond which (with no stabilising gains found) J is +inf.
DIVERGENCE_RATIO = 1e12
#: Certify a policy evaluation only if every recurrent Y_j >= CERT_MARGIN * pi_j * lambda_min(W).
CERT_MARGIN = 0.5
#: Stationary probabilities below this are treated as transient (exactly 0): such a mode
#: changes J by O(pi_j) relative, far below any tolerance, and would underflow the solver.
PI_TRANSIENT = 1e-13


@dataclass(frozen=True, eq=False)
class EstimationProblem:
    """The estimation side of the MJLS (eqs. 1, 2, 3, 6).

    a (n, n): state matrix A; w (n, n): process noise W > 0; c (b, n): output matrix C;
    v_gps (b, b): V1 > 0; v_camera (b, b): V2 > 0.
    """

    a: np.ndarray
    w: np.ndarray
    c: np.ndarray
    v_gps: np.ndarray
    v_camera: np.ndarray
    _blocks: list = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("a", "w", "c", "v_gps", "v_camera"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n = self.a.shape[0]
        b = self.c.shape[0]
        if self.a.shape != (n, n) or self.w.shape != (n, n) or self.c.shape != (b, n):
            raise ValueError(f"shape mismatch: A {self.a.shape}, W {self.w.shape}, C {self.c.shape}")
        if self.v_gps.shape != (b, b) or self.v_camera.shape != (b, b):
            raise ValueError(f"V1 {self.v_gps.shape} and V2 {self.v_camera.shape} must be ({b}, {b})")

    @classmethod
    def paper(cls) -> "EstimationProblem":
        """The paper's scenario: quadrotor of Section V-A, C = I, W = V1 = I, V2 = 4 I."""
        from ..model.quadrotor import linear_model

        a, _ = linear_model()
        n = a.shape[0]
        return cls(a, np.eye(n), np.eye(n), np.eye(n), 4.0 * np.eye(n))

    @property
    def blocks(self) -> list["Block"]:
        """The decoupled components (see :func:`decouple`), computed once."""
        if self._blocks is None:
            object.__setattr__(self, "_blocks", decouple(self))
        return self._blocks


# --------------------------------------------------------------------------- maps


def riccati_map(x: np.ndarray, a: np.ndarray, w: np.ndarray, c: np.ndarray,
                r: np.ndarray) -> np.ndarray:
    """g_j(X) = A X A' + W - A X C' (C X C' + R)^-1 C X A' (eq. 21); x (..., n, n)."""
    return perspective_map(x, np.ones(np.shape(x)[:-2]), a, w, c, r)


def perspective_map(y: np.ndarray, pi: np.ndarray, a: np.ndarray, w: np.ndarray,
                    c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """h(Y, pi) = pi g(Y / pi), exact also at pi = 0 (where Y = 0 gives 0); y (..., n, n)."""
    pi = np.asarray(pi, dtype=float)
    ay = a @ y
    out = ay @ a.T + pi[..., None, None] * w
    if c.shape[0]:
        pis = np.where(pi > 0, pi, 1.0)[..., None, None]
        s = c @ y @ c.T + pis * r
        cya = c @ np.swapaxes(ay, -1, -2)  # C Y A'
        out = out - np.swapaxes(cya, -1, -2) @ np.linalg.solve(s, cya)
    return _sym(out)


def _gain(y: np.ndarray, pi: np.ndarray, a: np.ndarray, c: np.ndarray,
          r: np.ndarray) -> np.ndarray:
    """Optimal gain K = A Y C' (C Y C' + pi R)^-1 of the gain form of h; (..., n, b)."""
    if c.shape[0] == 0:
        return np.zeros(y.shape[:-2] + (a.shape[0], 0))
    pis = np.where(pi > 0, pi, 1.0)[..., None, None]
    s = c @ y @ c.T + pis * r
    cya = c @ y @ a.T
    return np.swapaxes(np.linalg.solve(s, cya), -1, -2)


def _sym(x: np.ndarray) -> np.ndarray:
    return 0.5 * (x + np.swapaxes(x, -1, -2))


# --------------------------------------------------------------------------- decoupling


@dataclass(frozen=True, eq=False)
class Block:
    """One decoupled component: states ``states`` and measurement rows ``rows`` of the
    full problem, its sub-matrices, and how many equal components it stands for."""

    states: tuple[int, ...]
    rows: tuple[int, ...]
    problem: EstimationProblem
    multiplicity: int = 1


def connected_components(size: int, links) -> list[list[int]]:
    """The connected components of the graph on nodes 0..size-1 with edges ``links``
    (pairs), each a sorted list, in the order of their smallest node (union-find)."""
    parent = list(range(size))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in links:
        parent[find(int(i))] = find(int(j))
    groups: dict[int, list[int]] = {}
    for node in range(size):
        groups.setdefault(find(node), []).append(node)
    return sorted(groups.values())


def decouple(problem: EstimationProblem) -> list[Block]:
    """Split the problem into independent blocks from the sparsity of its matrices.

    States i, j are coupled if A, W link them; a measurement row couples the states it
    reads; V1, V2 couple measurement rows. The bound is block diagonal in the components
    and J is the sum of their traces. Components equal up to a sign change of states
    (and of the matching measurement rows) are merged into one with a multiplicity.
    """
    n, b = problem.a.shape[0], problem.c.shape[0]
    links = [(i, j) for mat in (problem.a, problem.w) for i, j in zip(*np.nonzero(mat))]
    links += [(n + r, s) for r, s in zip(*np.nonzero(problem.c))]
    links += [(n + r1, n + r2) for mat in (problem.v_gps, problem.v_camera)
              for r1, r2 in zip(*np.nonzero(mat))]
    blocks: list[Block] = []
    for nodes in connected_components(n + b, links):
        states = tuple(i for i in nodes if i < n)
        rows = tuple(i - n for i in nodes if i >= n)
        if not states:  # a measurement row reading nothing: carries no information
            continue
        sub = EstimationProblem(
            problem.a[np.ix_(states, states)], problem.w[np.ix_(states, states)],
            problem.c[np.ix_(rows, states)], problem.v_gps[np.ix_(rows, rows)],
            problem.v_camera[np.ix_(rows, rows)])
        for k, other in enumerate(blocks):
            if _equivalent(sub, other.problem):
                blocks[k] = Block(other.states, other.rows, other.problem, other.multiplicity + 1)
                break
        else:
            blocks.append(Block(states, rows, sub))
    return blocks


def _equivalent(x: EstimationProblem, y: EstimationProblem) -> bool:
    """True if y = x after flipping the signs of some states (and measurement rows)."""
    if x.a.shape != y.a.shape or x.c.shape != y.c.shape or x.a.shape[0] > 8:
        return False
    n, b = x.a.shape[0], x.c.shape[0]

    def same(u: np.ndarray, v: np.ndarray) -> bool:  # equal up to rounding of e.g. expm
        scale = max(float(np.max(np.abs(u), initial=0.0)), float(np.max(np.abs(v), initial=0.0)))
        return bool(np.all(np.abs(u - v) <= 1e-13 * scale))

    for signs in product((1.0, -1.0), repeat=n):
        t = np.array(signs)
        if not (same(x.a * np.outer(t, t), y.a) and same(x.w * np.outer(t, t), y.w)):
            continue
        ct = x.c * t[None, :]
        s = np.ones(b)
        ok = True
        for row in range(b):
            if same(ct[row], y.c[row]):
                continue
            if same(-ct[row], y.c[row]):
                s[row] = -1.0
            else:
                ok = False
                break
        if ok and same(x.v_gps * np.outer(s, s), y.v_gps) \
                and same(x.v_camera * np.outer(s, s), y.v_camera):
            return True
    return False


# --------------------------------------------------------------------------- solver


def _solve_block(prob: EstimationProblem, wait: int, alpha: float, p: np.ndarray,
                 q: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
    """J of one block at points (p, q), shape (N,); +inf where the bound diverges.

    The folded system, for unknowns Y_1, Y_2, Y_m (h1, hc: GPS / camera measurement
    update of eq. 21 in perspective form; h0 = A Y A' + pi W: no measurement):

    Y_1 = (1-p)(1-a)[h1(Y_1) + h1(Y_2)] + q(1-a) h1(Y_m)
    Y_2 = (1-p) a  [h0(Y_1) + h0(Y_2)] + q a   h0(Y_m)
    D = 0:  Y_m = p [hc(Y_1) + hc(Y_2)] + (1-q) hc(Y_m)
    D >= 1: Y_m = hc(A^D M A^D' + pi_c S_D, pi_c),  M = p (Y_1 + Y_2) + (1-q) Y_m,
            S_D = sum_{l<D} A^l W A^l'; the wait modes hold A^l M A^l' + pi_c S_l.

    Solved point by point by the compiled kernel (:mod:`securetrack_cli.kernel`).
    """
    from .kernels import paper as kernel

    limit = DIVERGENCE_RATIO * max(float(np.trace(prob.w)), 1e-300)
    return kernel.solve(prob.a, prob.w, prob.c, prob.v_gps, prob.v_camera, wait, alpha, p, q,
                        tol, max_iter, limit, PI_TRANSIENT, CERT_MARGIN)


def _paper_problem(system: System) -> EstimationProblem | None:
    """The EstimationProblem of a System with the paper's structure (cached), else None."""
    if system not in _PAPER:
        mats = system.paper_matrices()
        _PAPER[system] = None if mats is None else EstimationProblem(*mats)
    return _PAPER[system]


def uses_paper_kernel(system: System) -> bool:
    """Whether the bound of ``system`` is solved by the paper's specialised kernel (its
    structure is the paper's) rather than the general one."""
    return _paper_problem(system) is not None


def _system_blocks(system: System) -> list:
    if system not in _BLOCKS:
        from .general import decouple

        _BLOCKS[system] = decouple(system)
    return _BLOCKS[system]


_PAPER: "weakref.WeakKeyDictionary[System, EstimationProblem | None]" = weakref.WeakKeyDictionary()
_BLOCKS: "weakref.WeakKeyDictionary[System, list]" = weakref.WeakKeyDictionary()


def j_est_policies(system: System | EstimationProblem, policies: np.ndarray, *, alpha: float,
                   wait: int, tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est = tr(Pibar) of eq. (22) for switching matrices ``policies`` (..., N, N)
    (row i: after selectable sensor i measures or is tried and jammed, the next sensor),
    shape (...); +inf where the bound diverges, NaN where the chain has no unique
    stationary distribution. For N = 2, policy [[1-p, p], [q, 1-q]] is eq. (5)'s (p, q).
    """
    from .general import chain_state, solve_block

    policies = np.asarray(policies, dtype=float)
    if isinstance(system, EstimationProblem):
        system = System.paper(system.a, system.w, system.c, system.v_gps, system.v_camera)
    n_sel = system.n_selectable
    if policies.shape[-2:] != (n_sel, n_sel):
        raise ValueError(f"policies must be (..., {n_sel}, {n_sel}) for {n_sel} selectable "
                         f"sensors, got {policies.shape}")
    shape = policies.shape[:-2]
    flat = policies.reshape((-1, n_sel, n_sel))
    paper = _paper_problem(system)
    if paper is not None:
        return j_est_points(paper, wait, alpha, flat[:, 0, 1], flat[:, 1, 0], tol,
                            max_iter).reshape(shape)
    total = np.zeros(flat.shape[0])
    if flat.shape[0]:
        state = chain_state(system, int(wait), float(alpha), flat)  # shared by the blocks
        for blk in _system_blocks(system):
            limit = DIVERGENCE_RATIO * max(float(np.trace(blk.system.w)), 1e-300)
            total += blk.multiplicity * solve_block(blk.system, int(wait), float(alpha), flat,
                                                    tol, max_iter, limit, CERT_MARGIN, state)
    return total.reshape(shape)


def j_est_points(problem: EstimationProblem | System, wait: int, alpha: float, p: np.ndarray,
                 q: np.ndarray, tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est = tr(Pibar(p, q)) of eq. (22) at points p, q (same shape); +inf if divergent,
    NaN at p = q = 0 (no unique stationary distribution). ``problem`` is the paper's
    EstimationProblem or any two-sensor :class:`~securetrack_cli.scenario.System`."""
    if isinstance(problem, System):
        paper = _paper_problem(problem)
        if paper is None:
            from ..model.chain import policy_matrix

            return j_est_policies(problem, policy_matrix(p, q), alpha=alpha, wait=wait,
                                  tol=tol, max_iter=max_iter)
        problem = paper
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shape = np.broadcast(p, q).shape
    pf = np.broadcast_to(p, shape).ravel()
    qf = np.broadcast_to(q, shape).ravel()
    valid = (pf + qf) > 0
    total = np.zeros(pf.size)
    idx = np.flatnonzero(valid)
    for blk in problem.blocks:
        total[idx] += blk.multiplicity * _solve_block(blk.problem, wait, alpha, pf[idx],
                                                      qf[idx], tol, max_iter)
    total[~valid] = np.nan
    return total.reshape(shape)


def j_est_grid(problem: EstimationProblem | System, wait: int, alpha: float, p: np.ndarray,
               q: np.ndarray, tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est over the grid p x q, shape (n_p, n_q) (one (D, alpha) slice of a sweep)."""
    pp, qq = np.meshgrid(np.asarray(p, float), np.asarray(q, float), indexing="ij")
    return j_est_points(problem, wait, alpha, pp, qq, tol, max_iter)


def j_est(p: float, q: float, alpha: float, wait: int,
          problem: EstimationProblem | None = None, tol: float = 1e-9,
          max_iter: int = 100_000) -> float:
    """J_est(p, q) = tr(Pibar(p, q)) (eq. 22) at one point; the paper's scenario by default."""
    problem = problem or EstimationProblem.paper()
    return float(j_est_points(problem, wait, alpha, np.array([p]), np.array([q]), tol,
                              max_iter)[0])


def optimum(j: np.ndarray, p: np.ndarray, q: np.ndarray,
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
