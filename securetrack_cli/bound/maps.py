"""The maps of eqs. (21)-(22) in plain numpy, batched over leading axes.

g_j(X) = A X A' + W - A X C_j' (C_j X C_j' + R_j)^-1 C_j X A' is the Riccati map of
eq. (21). The bound is solved for Y_j = pi_j Pibar_j, so the code uses its perspective
h(Y, pi) = pi g(Y / pi), which is exact also at pi = 0 (a transient mode, Y = 0). The
compiled kernels implement the same maps; these forms are for tests and references.
"""
from __future__ import annotations

import numpy as np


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


def _sym(x: np.ndarray) -> np.ndarray:
    return 0.5 * (x + np.swapaxes(x, -1, -2))
