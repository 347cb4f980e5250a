"""Small dense linear algebra in plain numpy: the zero-order hold (eq. 1), the matrix
exponential behind it, LAPACK's balancing, and the observability, controllability and
stabilisability tests that name the states they fail on.

No scipy: a sweep served from the cache validates its config, hence discretises the model,
and must start fast.
"""
from __future__ import annotations

import numpy as np


def zoh(ac: np.ndarray, bc: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: A = e^{Ac Ts}, B = int_0^Ts e^{Ac s} ds Bc (eq. 1)."""
    n, k = bc.shape
    aug = np.zeros((n + k, n + k))
    aug[:n, :n] = ac
    aug[:n, n:] = bc
    phi = expm(aug * ts)
    return phi[:n, :n], phi[:n, n:]


def _names(n: int, names: tuple[str, ...] | list[str] | None) -> list[str]:
    """The n state names: ``names`` if given, else the indices."""
    if names is not None:
        if len(names) != n:
            raise ValueError(f"{len(names)} state names for {n} states")
        return [str(x) for x in names]
    return [str(i) for i in range(n)]


def _subspace_states(basis: np.ndarray, tol: float = 1e-9,
                     names: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """Names of the states with a non-zero component in the subspace spanned by ``basis``."""
    if basis.size == 0:
        return []
    weight = np.linalg.norm(basis, axis=1)
    labels = _names(len(weight), names)
    return [labels[i] for i in np.flatnonzero(weight > tol)]


def _null_basis(mat: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``mat``."""
    u, s, vt = np.linalg.svd(mat)
    scale = s[0] if s.size and s[0] > 0 else 1.0
    rank = int(np.sum(s > rtol * scale))
    return vt[rank:].T


def _scaled(a: np.ndarray) -> np.ndarray:
    """Diagonal state scaling that balances A, so rank tests are not fooled by units."""
    return balance_scaling(a)


_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}
_THETA = ((3, 1.495585217958292e-2), (5, 2.539398330063230e-1), (7, 9.504178996162932e-1),
          (9, 2.097847961257068e0))
_THETA13 = 5.371920351148152


def expm(x: np.ndarray) -> np.ndarray:
    """Matrix exponential e^X, (n, n): Pade approximant with scaling and squaring
    (Higham 2005, the algorithm of scipy.linalg.expm before 1.9)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    eye = np.eye(n)
    norm = float(np.max(np.sum(np.abs(x), axis=0), initial=0.0))
    if not np.isfinite(norm):
        raise ValueError("expm: matrix is not finite")
    x2 = x @ x
    for m, theta in _THETA:
        if norm <= theta:
            b = _PADE[m]
            u_even, v_even = b[1] * eye, b[0] * eye
            power = eye
            for k in range(1, m // 2 + 1):
                power = power @ x2
                u_even = u_even + b[2 * k + 1] * power
                v_even = v_even + b[2 * k] * power
            return np.linalg.solve(v_even - x @ u_even, v_even + x @ u_even)
    s = max(0, int(np.ceil(np.log2(norm / _THETA13))))
    if s > 53:  # 2^s squarings amplify the rounding of the Pade step (1e-16) beyond 1:
        return np.full((n, n), np.nan)  # no meaningful result (scipy returns NaN/garbage too)
    y = np.ldexp(x, -s)  # exact; x / 2.0 ** s overflows to x / inf = 0 for s > 1023
    b = _PADE[13]
    y2 = y @ y
    y4 = y2 @ y2
    y6 = y4 @ y2
    u = y @ (y6 @ (b[13] * y6 + b[11] * y4 + b[9] * y2) + b[7] * y6 + b[5] * y4 + b[3] * y2
             + b[1] * eye)
    v = y6 @ (b[12] * y6 + b[10] * y4 + b[8] * y2) + b[6] * y6 + b[4] * y4 + b[2] * y2 \
        + b[0] * eye
    r = np.linalg.solve(v - u, v + u)
    for _ in range(s):
        r = r @ r
    return r


def balance_scaling(a: np.ndarray) -> np.ndarray:
    """Diagonal d (powers of 2) such that D^-1 A D has rows and columns of similar 2-norm
    (LAPACK dgebal, job 'S', no permutation: what scipy.linalg.matrix_balance returns as its
    scaling with permute=False), shape (n,)."""
    a = np.array(a, dtype=float)
    n = a.shape[0]
    d = np.ones(n)
    radix = 2.0
    sfmin1 = np.finfo(float).tiny / np.finfo(float).eps
    sfmin2 = sfmin1 * radix
    sfmax1, sfmax2 = 1.0 / sfmin1, 1.0 / sfmin2
    converged = False
    while not converged:
        converged = True
        for i in range(n):
            c = float(np.linalg.norm(a[:, i]))
            r = float(np.linalg.norm(a[i, :]))
            ca = float(np.max(np.abs(a[:, i])))
            ra = float(np.max(np.abs(a[i, :])))
            if c == 0.0 or r == 0.0:
                continue
            g = r / radix
            f = 1.0
            s = c + r
            while c < g and max(f, c, ca) < sfmax2 and min(r, g, ra) > sfmin2:
                f, c, ca, r, g, ra = f * radix, c * radix, ca * radix, r / radix, g / radix, \
                    ra / radix
            g = c / radix
            while g >= r and max(r, ra) < sfmax2 and min(f, c, g, ca) > sfmin2:
                f, c, g, ca, r, ra = f / radix, c / radix, g / radix, ca / radix, r * radix, \
                    ra * radix
            if c + r >= 0.95 * s:
                continue
            if f < 1.0 and d[i] < 1.0 and f * d[i] <= sfmin1:
                continue
            if f > 1.0 and d[i] > 1.0 and d[i] >= sfmax1 / f:
                continue
            d[i] *= f
            a[i, :] /= f
            a[:, i] *= f
            converged = False
    return d


def unobservable_states(a: np.ndarray, c: np.ndarray,
                        names: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """States with a component in the unobservable subspace of (A, C) (PBH-free rank test).
    ``names``: the n state names (default: their indices)."""
    n = a.shape[0]
    if c.shape[0] == 0:
        return _names(n, names)
    d = _scaled(a)
    ab = a / d[:, None] * d[None, :]
    cb = c * d[None, :]
    obs = np.vstack([cb @ np.linalg.matrix_power(ab, k) for k in range(n)])
    return _subspace_states(_null_basis(obs), names=names)


def uncontrollable_states(a: np.ndarray, b: np.ndarray,
                          names: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """States with a component orthogonal to the controllable subspace of (A, B).
    ``names``: the n state names (default: their indices)."""
    n = a.shape[0]
    d = _scaled(a)
    ab = a / d[:, None] * d[None, :]
    bb = b / d[:, None]
    ctrb = np.hstack([np.linalg.matrix_power(ab, k) @ bb for k in range(n)])
    return _subspace_states(_null_basis(ctrb.T), names=names)


def unstabilisable_states(a: np.ndarray, b: np.ndarray,
                          names: tuple[str, ...] | list[str] | None = None,
                          margin: float = 1e-9) -> list[str]:
    """States of the modes of (A, B) that no input reaches and that do not decay by
    themselves (|lambda| >= 1 - margin): empty iff (A, B) is stabilisable (discrete time).

    Kalman decomposition: with Vu an orthonormal basis of the complement of the
    controllable subspace, A is block triangular and its uncontrollable part is
    A_uu = Vu' A Vu; the states named are the support of Vu w for the left eigenvectors w
    of A_uu with |lambda| >= 1 - margin (A balanced first, as the rank tests above)."""
    n = a.shape[0]
    d = _scaled(a)
    ab = a / d[:, None] * d[None, :]
    bb = b / d[:, None]
    ctrb = np.hstack([np.linalg.matrix_power(ab, k) @ bb for k in range(n)])
    vu = _null_basis(ctrb.T)
    if vu.size == 0:
        return []
    lam, left = np.linalg.eig((vu.T @ ab @ vu).T)
    bad = np.abs(lam) >= 1.0 - margin
    if not bad.any():
        return []
    w = np.abs(vu @ left[:, bad])
    w /= np.max(w, axis=0, keepdims=True)
    return _subspace_states(w, tol=1e-8, names=names)

