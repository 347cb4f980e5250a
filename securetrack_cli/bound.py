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
  Stabilising gains are taken from plain value iteration Y <- F(Y) started at 0.
* divergence: value iteration from 0 increases monotonically to the fixed point if it
  exists. A point is +inf when no stabilising gains are found and the iterate exceeds
  DIVERGENCE_RATIO * tr(W), or when ``max_iter`` value iterations do not certify it,
  or (immediately) when no recurrent mode measures and A is not Schur.

Everything is batched over many (p, q) points at once.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

import numpy as np

from .chain import stationary_distribution

#: Value-iteration bound beyond which (with no stabilising gains found) J is +inf.
DIVERGENCE_RATIO = 1e12
#: Certify a policy evaluation only if every recurrent Y_j >= CERT_MARGIN * pi_j * lambda_min(W).
CERT_MARGIN = 0.5
#: Stationary probabilities below this are treated as transient (exactly 0): such a mode
#: changes J by O(pi_j) relative, far below any tolerance, and would underflow the solver.
PI_TRANSIENT = 1e-13
_MAX_NEWTON = 60
_CHUNK_ELEMENTS = 2e7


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
        from .model import linear_model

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


def decouple(problem: EstimationProblem) -> list[Block]:
    """Split the problem into independent blocks from the sparsity of its matrices.

    States i, j are coupled if A, W link them; a measurement row couples the states it
    reads; V1, V2 couple measurement rows. The bound is block diagonal in the components
    and J is the sum of their traces. Components equal up to a sign change of states
    (and of the matching measurement rows) are merged into one with a multiplicity.
    """
    n, b = problem.a.shape[0], problem.c.shape[0]
    parent = list(range(n + b))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(i: int, j: int) -> None:
        parent[find(i)] = find(j)

    for mat in (problem.a, problem.w):
        for i, j in zip(*np.nonzero(mat)):
            union(int(i), int(j))
    for r, s in zip(*np.nonzero(problem.c)):
        union(n + int(r), int(s))
    for mat in (problem.v_gps, problem.v_camera):
        for r1, r2 in zip(*np.nonzero(mat)):
            union(n + int(r1), n + int(r2))
    groups: dict[int, list[int]] = {}
    for node in range(n + b):
        groups.setdefault(find(node), []).append(node)
    blocks: list[Block] = []
    for nodes in sorted(groups.values()):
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


# --------------------------------------------------------------------------- folded system


class _Folded:
    """Eq. (22) for one block with the wait modes folded in: unknowns Y_1, Y_2, Y_m.

    Y_1 = (1-p)(1-a)[h1(Y_1) + h1(Y_2)] + q(1-a) h1(Y_m)
    Y_2 = (1-p) a  [h0(Y_1) + h0(Y_2)] + q a   h0(Y_m)           (h0: no measurement)
    D = 0:  Y_m = p [hc(Y_1) + hc(Y_2)] + (1-q) hc(Y_m)
    D >= 1: Y_m = hc(A^D M A^D' + pi_c S_D, pi_c),  M = p (Y_1 + Y_2) + (1-q) Y_m,
            S_D = sum_{l<D} A^l W A^l', and the wait modes hold A^l M A^l' + pi_c S_l.
    """

    def __init__(self, prob: EstimationProblem, wait: int, alpha: float,
                 p: np.ndarray, q: np.ndarray):
        self.a, self.w, self.c = prob.a, prob.w, prob.c
        self.v1, self.v2 = prob.v_gps, prob.v_camera
        self.n = n = prob.a.shape[0]
        self.wait, self.alpha = wait, float(alpha)
        self.p, self.q = p, q
        pi = stationary_distribution(p, q, alpha, wait)
        pi = np.where(pi < PI_TRANSIENT, 0.0, pi)
        self.pi1, self.pi2, self.pic = pi[:, 0], pi[:, 1], pi[:, -1]
        self.pis = np.stack([self.pi1, self.pi2, self.pic], axis=1)  # (N, 3)
        self.recurrent = self.pis > 0
        self.linear = ~(self.recurrent[:, 0] | self.recurrent[:, 2]) | (prob.c.shape[0] == 0)
        ad = np.eye(n)
        sd = np.zeros((n, n))
        gram = np.zeros((n, n))
        s_total = 0.0
        for _ in range(wait):
            sd = sd + ad @ self.w @ ad.T
            ad = self.a @ ad
            gram = gram + ad.T @ ad
            s_total += np.trace(sd)
        self.ad, self.sd, self.gram, self.s_total = ad, sd, gram, s_total
        self.lam_w = float(np.linalg.eigvalsh(self.w)[0])
        iu = np.triu_indices(n)
        self.iu = iu
        self.s = len(iu[0])
        dup = np.zeros((n * n, self.s))  # duplication matrix: vec(Y) = dup @ vech(Y)
        for col, (i, k) in enumerate(zip(*iu)):
            dup[i * n + k, col] = dup[k * n + i, col] = 1.0
        self.dup = dup
        self.eye3s = np.eye(3 * self.s)
        self.a_op = self._vech_op(self.a[None])[0]
        al = self.alpha
        self.w1 = np.stack([(1 - p) * (1 - al), (1 - p) * (1 - al), q * (1 - al)], axis=1)
        self.w2 = np.stack([(1 - p) * al, (1 - p) * al, q * al], axis=1)
        self.wm = np.stack([p, p, 1 - q], axis=1)

    # ---- value iteration
    def apply(self, y: np.ndarray) -> np.ndarray:
        """F(Y) for stacked Y (N, 3, n, n)."""
        a, w, c, al = self.a, self.w, self.c, self.alpha
        p, q = self.p[:, None, None], self.q[:, None, None]
        pis = self.pis
        h1 = perspective_map(y, pis, a, w, c, self.v1)  # (N, 3, n, n)
        y1 = (1 - p) * (1 - al) * (h1[:, 0] + h1[:, 1]) + q * (1 - al) * h1[:, 2]
        ay = a @ y @ a.T
        y2 = (1 - p) * al * (ay[:, 0] + ay[:, 1]) + q * al * ay[:, 2] \
            + self.pi2[:, None, None] * w
        if self.wait == 0:
            hc = perspective_map(y, pis, a, w, c, self.v2)
            ym = p * (hc[:, 0] + hc[:, 1]) + (1 - q) * hc[:, 2]
        else:
            ym = perspective_map(self._pre_camera(y), self.pic, a, w, c, self.v2)
        return np.stack([y1, y2, ym], axis=1)

    def _pre_camera(self, y: np.ndarray) -> np.ndarray:
        """Y_{m-1} = A^D M A^D' + pi_c S_D (D >= 1)."""
        return self.ad @ self._m(y) @ self.ad.T + self.pic[:, None, None] * self.sd

    def _m(self, y: np.ndarray) -> np.ndarray:
        p, q = self.p[:, None, None], self.q[:, None, None]
        return p * (y[:, 0] + y[:, 1]) + (1 - q) * y[:, 2]

    def trace(self, y: np.ndarray) -> np.ndarray:
        """J = tr(sum over all m modes), the wait modes included (N,)."""
        j = np.einsum("bkii->b", y)
        if self.wait:
            j = j + np.einsum("ij,bij->b", self.gram, self._m(y)) + self.pic * self.s_total
        return j

    # ---- policy evaluation
    def _vech_op(self, phi: np.ndarray) -> np.ndarray:
        """Matrices of Y -> Phi Y Phi' on vech(Y) (upper triangle), (..., s, s).

        Row a = (i, k), column b = (j, l): Phi[i, j] Phi[k, l] (+ Phi[i, l] Phi[k, j] if
        j != l), computed as (rows of Phi (x) Phi) @ duplication matrix: one BLAS matmul.
        """
        i, k = self.iu
        lead = phi.shape[:-2]
        rows = phi[..., i, :, None] * phi[..., k, None, :]  # (..., s, n, n)
        flat = rows.reshape(-1, self.n * self.n) @ self.dup
        return flat.reshape(lead + (self.s, self.s))

    def evaluate(self, y: np.ndarray, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Policy evaluation at the gains optimal for Y: solve the linear eq. (22).

        Returns (Z (N, 3, n, n), certified (N,) bool). Certified means every recurrent
        Z_j >= CERT_MARGIN * pi_j * lambda_min(W) > 0, which holds iff the gains are
        mean-square stabilising (then Z bounds the fixed point from above). With
        ``check=False`` only finiteness is checked (used inside policy iteration, where
        stabilisation is inherited and monotone decrease is checked instead).
        """
        nb = y.shape[0]
        a, w, c, al, s, n = self.a, self.w, self.c, self.alpha, self.s, self.n
        p, q, pis = self.p, self.q, self.pis
        kt = np.swapaxes
        k1 = _gain(y, pis, a, c, self.v1)  # gains into the GPS mode, one per source mode
        phis = [a - k1 @ c]  # (N, 3, n, n)
        c1 = np.einsum("bi,bijk->bjk", self.w1 * pis, w + k1 @ self.v1 @ kt(k1, -1, -2))
        c2 = self.pi2[:, None, None] * w
        if self.wait == 0:
            kc = _gain(y, pis, a, c, self.v2)
            phis.append(a - kc @ c)
            cm = np.einsum("bi,bijk->bjk", self.wm * pis,
                           w + kc @ self.v2 @ kt(kc, -1, -2))
        else:
            kc = _gain(self._pre_camera(y), self.pic, a, c, self.v2)
            phic = a - kc @ c
            phis.append((phic @ self.ad)[:, None])  # one map, shared by the three sources
            cm = self.pic[:, None, None] * (phic @ self.sd @ kt(phic, -1, -2) + w
                                            + kc @ self.v2 @ kt(kc, -1, -2))
        ops = self._vech_op(np.concatenate(phis, axis=1))  # (N, 6 or 4, s, s)
        t = np.empty((nb, 3, 3, s, s))
        t[:, 0] = self.w1[:, :, None, None] * ops[:, 0:3]
        t[:, 1] = self.w2[:, :, None, None] * self.a_op
        t[:, 2] = self.wm[:, :, None, None] * ops[:, 3:]
        rhs = np.stack([self._vech(c1), self._vech(c2), self._vech(cm)], axis=1)
        transient = ~self.recurrent  # Y_j = 0 exactly: identity rows, zero right-hand side
        t[transient] = 0.0
        rhs[transient] = 0.0
        lhs = self.eye3s - t.transpose(0, 1, 3, 2, 4).reshape(nb, 3 * s, 3 * s)
        with np.errstate(all="ignore"):
            try:
                z = np.linalg.solve(lhs, rhs.reshape(nb, 3 * s, 1))[..., 0]
            except np.linalg.LinAlgError:
                z = np.stack([_safe_solve(m_, v_) for m_, v_ in zip(lhs, rhs.reshape(nb, -1))])
        zmat = self._unvech(z.reshape(nb, 3, s))
        finite = np.all(np.isfinite(zmat), axis=(1, 2, 3))
        zmat[~finite] = 0.0
        if not check:
            return zmat, finite
        lam = np.linalg.eigvalsh(zmat)[..., 0]  # (N, 3)
        ok = (lam >= CERT_MARGIN * pis * self.lam_w) | ~self.recurrent
        return zmat, finite & np.all(ok, axis=1)

    def _vech(self, x: np.ndarray) -> np.ndarray:
        return x[..., self.iu[0], self.iu[1]]

    def _unvech(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros(v.shape[:-1] + (self.n, self.n))
        out[..., self.iu[0], self.iu[1]] = v
        out[..., self.iu[1], self.iu[0]] = v
        return out

    def subset(self, mask: np.ndarray) -> "_Folded":
        new = object.__new__(_Folded)
        new.__dict__.update(self.__dict__)
        for name in ("p", "q", "pi1", "pi2", "pic", "pis", "recurrent", "linear", "w1", "w2",
                     "wm"):
            setattr(new, name, getattr(self, name)[mask])
        return new


def _safe_solve(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(m, v)
    except np.linalg.LinAlgError:
        return np.full_like(v, np.nan)


# --------------------------------------------------------------------------- solver


def _solve_block(prob: EstimationProblem, wait: int, alpha: float, p: np.ndarray,
                 q: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
    """J of one block at points (p, q), shape (N,); +inf where the bound diverges.

    Value iteration from Y = 0 runs for the points not yet solved; at iterations 1, 2, 3,
    4, 6, 9, ... the gains of the current iterate are tried: certified ones go to policy
    iteration. A point whose value iteration itself converges (geometric error estimate
    below ``tol``, as in the plain reference) is accepted from it.
    """
    fold = _Folded(prob, wait, alpha, p, q)
    nb = len(p)
    out = np.full(nb, np.inf)
    limit = DIVERGENCE_RATIO * max(float(np.trace(prob.w)), 1e-300)
    y = np.zeros((nb, 3) + prob.a.shape)
    j_prev = np.zeros(nb)
    inc_prev = np.full(nb, np.nan)
    pending = np.arange(nb)
    k, next_try = 0, 1
    while pending.size and k < max_iter:
        sub = fold.subset(pending)
        y[pending] = sub.apply(y[pending])
        k += 1
        done = np.zeros(pending.size, dtype=bool)
        if k == next_try:
            next_try = max(next_try + 1, int(next_try * 1.5))
            z, cert = sub.evaluate(y[pending])
            if cert.any():
                idx = np.flatnonzero(cert)
                j, conv = _newton(sub.subset(cert), z[cert], tol)
                out[pending[idx[conv]]] = j[conv]
                done[idx[conv]] = True
            done |= sub.linear  # a linear system is decided by one evaluation
        jv = sub.trace(y[pending])
        inc = jv - j_prev[pending]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = inc / inc_prev[pending]
            settled = (r < 1) & (inc * r / (1 - r) <= tol * jv) & (inc <= tol * jv)
        settled |= inc == 0
        settled &= ~done & np.isfinite(jv)
        out[pending[settled]] = jv[settled]
        j_prev[pending], inc_prev[pending] = jv, inc
        grown = ~np.isfinite(jv) | (jv > limit)
        pending = pending[~(done | settled | grown)]
    return out


def _newton(fold: _Folded, z: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Policy iteration from certified iterates z; returns (J (N,), converged (N,)).

    Each step evaluates the gains optimal for the last iterate; a stabilising policy's
    successor is stabilising and its value no larger, so a step that increases J or is not
    finite marks the point failed. The final iterate is certified positive definite again.
    """
    nb = z.shape[0]
    j = fold.trace(z)
    result = np.full(nb, np.nan)
    active = np.arange(nb)
    for _ in range(_MAX_NEWTON):
        if not active.size:
            break
        sub = fold.subset(active)
        znew, finite = sub.evaluate(z[active], check=False)
        jnew = sub.trace(znew)
        bad = ~finite | ~np.isfinite(jnew) | (jnew > j[active] * (1 + 1e-8))
        conv = ~bad & (np.abs(j[active] - jnew) <= tol * np.abs(jnew))
        z[active] = np.where(bad[:, None, None, None], z[active], znew)
        j[active] = np.where(bad, j[active], jnew)
        result[active[conv]] = jnew[conv]
        active = active[~(conv | bad)]
    done = np.flatnonzero(np.isfinite(result))
    if done.size:
        sub = fold.subset(done)
        lam = np.linalg.eigvalsh(z[done])[..., 0]
        ok = np.all((lam >= CERT_MARGIN * sub.pis * sub.lam_w) | ~sub.recurrent, axis=1)
        result[done[~ok]] = np.nan
    return result, np.isfinite(result)


def j_est_points(problem: EstimationProblem, wait: int, alpha: float, p: np.ndarray,
                 q: np.ndarray, tol: float = 1e-9, max_iter: int = 100_000) -> np.ndarray:
    """J_est = tr(Pibar(p, q)) of eq. (22) at points p, q (same shape); +inf if divergent,
    NaN at p = q = 0 (no unique stationary distribution)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shape = np.broadcast(p, q).shape
    pf = np.broadcast_to(p, shape).ravel()
    qf = np.broadcast_to(q, shape).ravel()
    valid = (pf + qf) > 0
    total = np.zeros(pf.size)
    for blk in problem.blocks:
        s = len(blk.states)
        chunk = max(1, int(_CHUNK_ELEMENTS // (3 * s * (s + 1) // 2) ** 2))
        idx = np.flatnonzero(valid)
        part = np.empty(idx.size)
        for lo in range(0, idx.size, chunk):
            sel = idx[lo:lo + chunk]
            part[lo:lo + chunk] = _solve_block(blk.problem, wait, alpha, pf[sel], qf[sel],
                                               tol, max_iter)
        total[idx] += blk.multiplicity * part
    total[~valid] = np.nan
    return total.reshape(shape)


def j_est_grid(problem: EstimationProblem, wait: int, alpha: float, p: np.ndarray,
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
