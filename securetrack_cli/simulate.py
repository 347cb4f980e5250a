"""Closed-loop Monte Carlo of the LQG tracker under GPS denial of service (paper V-C).

Pure numerics: arrays in, arrays out (no files, no configuration parsing).

Per run: the plant (linear, eq. 1, or the nonlinear rigid body of eqs. 25-26), the
sensor chain r_k of eq. (5) (:func:`chain.sample_modes`), measurements y = C x + R_r^{1/2} v
in the measuring modes 1 (GPS, R_1 = V1) and m (camera, R_m = V2) only, the time-varying
Kalman filter of eqs. (17)-(19) that knows r_k (a jammed GPS or a waiting camera is a
missing measurement, C_r = 0 exactly), and the tracker of eq. (15) with the feed-forward
of eq. (11) (:mod:`control`).

Conventions
-----------
* x^(k) is the one-step predictor based on I_k = {y_0^{k-1}, r_0^{k-1}, ...} (Section IV):
  x^(0) = 0, Pi_0 = X0; u(k) uses x^(k); then y(k) updates it and eq. (17) predicts
  x^(k+1) = A [x^(k) + K_k (y(k) - C_r x^(k))] + B u(k) with Pi_{k+1} of eq. (18).
  trace_cov[k] = tr(Pi_k), the quantity bounded by J_est = tr(Pibar) (eqs. 20-22).
* The linear state is the deviation from hover at the origin, which is the full state
  (hover is 0 except the thrust). The nonlinear plant gets T = m g + u_T and the torques
  u_tau, held over a sample and integrated by fixed-step RK4 (``NONLINEAR_SUBSTEPS``
  substeps); the process noise w(k) is added at the sample instants, as in eq. (1).
* Feed-forward: Lemma 4.2 is an infinite-horizon law and the reference is known, so
  q_k of eq. (11) is computed on the reference extended beyond the end of the run until
  the closed loop A Z has forgotten the truncation q_{N+1} = 0 (rho(AZ)^extra < 1e-13),
  which removes a spurious end-of-run transient.
* Per-run cost (eq. 7 for one run): cost = (1/T) sum_{k=0}^{T-1} ||x(k) - d_k||_Q^2 +
  ||u(k)||_R^2 with T = steps and u the deviation input.

Common random numbers and reproducibility
-----------------------------------------
Run i uses only ``np.random.default_rng(SeedSequence(seed).spawn(runs)[i])`` and draws,
in this order: z0 (n) standard normal (x0 = X0^{1/2} z0), attack uniforms (steps)
(a_k = u < alpha), switch uniforms (steps) (for :func:`chain.sample_modes`), process noise
(steps, n) standard normal (w = W^{1/2} z), measurement noise (steps, b) standard normal
(v = R_r^{1/2} z, drawn for every step whether or not it is used). Every policy of a call
sees the same draws. Runs are processed in fixed chunks of ``CHUNK_RUNS``; every array
operation acts on each run separately (stacked matmul, einsum, batched solves; never a
2-D BLAS product whose rounding depends on the number of rows), so the results do not
depend on ``n_jobs`` (bit for bit) nor on the chunking.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import bound, chain, control
from .model import QuadrotorParams

#: Runs per work unit (a joblib task); fixed so the partition never depends on n_jobs.
CHUNK_RUNS = 125
#: RK4 substeps per sample of the nonlinear plant.
NONLINEAR_SUBSTEPS = 4
#: The position error statistics "after the transient" start at this time [s].
SETTLE_TIME = 10.0
PLANTS = ("linear", "nonlinear")


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True, eq=False)
class SimulationInputs:
    """Everything numeric a simulation needs.

    A (n, n), B (n, l): discrete plant (eq. 1); C (b, n): output matrix; W (n, n) > 0:
    process noise; V1, V2 (b, b) > 0: GPS and camera noise covariances (R_1, R_m);
    X0 (n, n) >= 0: initial covariance; Q (n, n) > 0, R (l, l) > 0: the weights of eq. (7);
    params: the quadrotor (for the nonlinear plant); center (3,), radius [m], period [s]:
    the circular reference; duration [s], sample_time [s].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    X0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    center: tuple[float, float, float] = (0.0, 0.0, 30.0)
    radius: float = 30.0
    period: float = 60.0
    duration: float = 60.0
    sample_time: float = 0.1

    def __post_init__(self) -> None:
        for name in ("A", "B", "C", "W", "V1", "V2", "X0", "Q", "R"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))
        n, l, b = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        expect = {"A": (n, n), "B": (n, l), "C": (b, n), "W": (n, n), "V1": (b, b),
                  "V2": (b, b), "X0": (n, n), "Q": (n, n), "R": (l, l)}
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected {shape}")
        if len(self.center) != 3:
            raise ValueError("center must have 3 coordinates")
        if not (self.duration > 0 and self.sample_time > 0 and self.period > 0):
            raise ValueError("duration, sample_time and period must be positive")
        if n < 3:
            raise ValueError("the state must start with the 3 positions")
        if abs(self.sample_time - self.params.sample_time) > 1e-12 * self.sample_time:
            raise ValueError(f"sample_time {self.sample_time} differs from the model's "
                             f"{self.params.sample_time} (A, B are discretised at the latter)")

    @property
    def steps(self) -> int:
        """Number of control steps, round(duration / sample_time)."""
        return int(round(self.duration / self.sample_time))

    @property
    def problem(self) -> bound.EstimationProblem:
        """The estimation side (A, W, C, V1, V2) for the bound of eq. (22)."""
        return bound.EstimationProblem(self.A, self.W, self.C, self.V1, self.V2)

    @classmethod
    def from_scenario(cls, scenario) -> "SimulationInputs":
        """Build from a ``Scenario``: ``scenario.matrices()`` (keys A, B, C, W, V1, V2, X0),
        ``scenario.model.params()`` and ``scenario.simulation`` (center, radius, period,
        duration, Q, R). The sample time is the model's (the one A, B are discretised at)."""
        mats = scenario.matrices()
        params = scenario.model.params()
        sim = scenario.simulation
        return cls(A=mats["A"], B=mats["B"], C=mats["C"], W=mats["W"], V1=mats["V1"],
                   V2=mats["V2"], X0=mats["X0"], Q=np.asarray(sim.Q), R=np.asarray(sim.R),
                   params=params, center=tuple(sim.center), radius=float(sim.radius),
                   period=float(sim.period), duration=float(sim.duration),
                   sample_time=float(params.sample_time))


@dataclass(frozen=True, eq=False)
class PolicyResult:
    """One policy's Monte Carlo. Arrays over runs; k = 0..steps for states, 0..steps-1
    for the chain. ``J_bound`` = J_est(p, q) of eq. (22) (+inf if the bound diverges)."""

    p: float
    q: float
    J_bound: float
    position: np.ndarray   # (runs, steps+1, 3)
    error: np.ndarray      # (runs, steps+1) ||position - reference position||
    trace_cov: np.ndarray  # (runs, steps+1) tr(Pi_k), eq. (18)
    sensor: np.ndarray     # (runs, steps) int8, chain state r_k (1-based)
    attack: np.ndarray     # (runs, steps) bool, a_k
    cost: np.ndarray       # (runs,) eq. (7) for one run
    extra: dict = field(default_factory=dict)  # a mode sampler's own arrays (adaptive.py)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """time (steps+1,) [s]; reference (steps+1, 3) positions d_k; policies by name."""

    time: np.ndarray
    reference: np.ndarray
    policies: dict[str, PolicyResult]
    alpha: float
    wait: int
    plant: str
    seed: int
    alpha_true: np.ndarray | None = None  # (steps,) true alpha_k of a time-varying attacker


# --------------------------------------------------------------------------- pieces


def _factor(m: np.ndarray) -> np.ndarray:
    """F with F F' = m for m >= 0 (Cholesky, or a symmetric square root if singular)."""
    try:
        return np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        lam, vec = np.linalg.eigh(0.5 * (m + m.T))
        return vec * np.sqrt(np.clip(lam, 0.0, None))[None, :]


@dataclass(frozen=True, eq=False)
class Draws:
    """The random numbers of a set of runs (see the module docstring for the order)."""

    z0: np.ndarray      # (runs, n)
    u_attack: np.ndarray  # (runs, steps)
    u_switch: np.ndarray  # (runs, steps)
    zw: np.ndarray      # (runs, steps, n)
    zv: np.ndarray      # (runs, steps, b)

    def attack(self, alpha: float) -> np.ndarray:
        return self.u_attack < alpha


def draw_runs(seed: int, runs: int, indices, n: int, b: int, steps: int) -> Draws:
    """The draws of runs ``indices`` (of ``runs``) from their own spawned generators."""
    children = np.random.SeedSequence(seed).spawn(runs)
    z0, ua, us, zw, zv = [], [], [], [], []
    for i in indices:
        rng = np.random.default_rng(children[i])
        z0.append(rng.standard_normal(n))
        ua.append(rng.random(steps))
        us.append(rng.random(steps))
        zw.append(rng.standard_normal((steps, n)))
        zv.append(rng.standard_normal((steps, b)))
    return Draws(np.array(z0).reshape(-1, n), np.array(ua).reshape(-1, steps),
                 np.array(us).reshape(-1, steps), np.array(zw).reshape(-1, steps, n),
                 np.array(zv).reshape(-1, steps, b))


@dataclass(frozen=True, eq=False)
class Tracker:
    """The controller of Lemma 4.2 for one reference: S, L, Z (eqs. 9-10), q (eq. 11) and
    eq. (15) split as u(k) = -K x^(k) + ff[k], K = L^-1 B' S A, ff[k] = L^-1 B' (S d_{k+1} - q_{k+1})."""

    S: np.ndarray
    L: np.ndarray
    Z: np.ndarray
    K: np.ndarray
    d: np.ndarray    # (steps+2, n)
    qff: np.ndarray  # (steps+2, n)
    ff: np.ndarray   # (steps, l)

    @classmethod
    def build(cls, inputs: SimulationInputs) -> "Tracker":
        a, b = inputs.A, inputs.B
        s, ell, z = control.lqr_steady_state(a, b, inputs.Q, inputs.R)
        steps = inputs.steps
        rho = float(np.max(np.abs(np.linalg.eigvals(a @ z))))
        extra = 0 if rho == 0 else int(min(20_000, math.ceil(math.log(1e-13) / math.log(min(rho, 1 - 1e-12)))))
        d_ext = control.circle_reference(inputs.center, inputs.radius, inputs.period,
                                         inputs.sample_time, steps + extra)
        q_ext = control.feedforward(a, s, z, d_ext)
        d, qff = d_ext[:steps + 2], q_ext[:steps + 2]
        k_gain, g = control.tracking_gains(a, b, s, ell)
        ff = (d[1:steps + 1] @ s.T - qff[1:steps + 1]) @ g.T
        return cls(s, ell, z, k_gain, d, qff, ff)


def dynamics_batch(x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """:func:`model.continuous_dynamics` (eqs. 25-26) for many states at once.

    x (runs, 12), u (runs, 4) = (T, tau) with T the total thrust. Returns dx/dt (runs, 12).
    """
    m, g = params.mass, params.gravity
    drag = np.asarray(params.drag, dtype=float)
    inertia = np.asarray(params.inertia, dtype=float)
    phi, theta, psi = x[:, 3], x[:, 4], x[:, 5]
    vel, eta_dot = x[:, 6:9], x[:, 9:12]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    re3 = np.stack([cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf], axis=1)
    acc = (re3 * u[:, :1] - drag * vel) / m
    acc[:, 2] -= g
    zero, one = np.zeros_like(phi), np.ones_like(phi)
    w = np.stack([np.stack([one, zero, -st], 1), np.stack([zero, cf, sf * ct], 1),
                  np.stack([zero, -sf, cf * ct], 1)], 1)
    dphi, dtheta = eta_dot[:, 0], eta_dot[:, 1]
    w_dot = np.stack([
        np.stack([zero, zero, -ct * dtheta], 1),
        np.stack([zero, -sf * dphi, cf * ct * dphi - sf * st * dtheta], 1),
        np.stack([zero, -cf * dphi, -sf * ct * dphi - cf * st * dtheta], 1)], 1)
    omega = np.einsum("bij,bj->bi", w, eta_dot)
    i_omega = inertia * omega
    mass_matrix = np.einsum("bki,k,bkj->bij", w, inertia, w)
    coriolis = np.einsum("bki,bk->bi", w,
                         inertia * np.einsum("bij,bj->bi", w_dot, eta_dot) + np.cross(omega, i_omega))
    eta_ddot = np.linalg.solve(mass_matrix, (u[:, 1:4] - coriolis)[..., None])[..., 0]
    return np.concatenate([vel, eta_dot, acc, eta_ddot], axis=1)


def nonlinear_step(x: np.ndarray, u_dev: np.ndarray, params: QuadrotorParams, dt: float,
                   substeps: int = NONLINEAR_SUBSTEPS) -> np.ndarray:
    """Integrate eqs. (25)-(26) over one sample with the input held (RK4, ``substeps``).
    ``u_dev`` (runs, 4) is the deviation from hover: T = m g + u_T. x (runs, 12)."""
    u = u_dev.copy()
    u[:, 0] += params.mass * params.gravity
    h = dt / substeps
    for _ in range(substeps):
        k1 = dynamics_batch(x, u, params)
        k2 = dynamics_batch(x + 0.5 * h * k1, u, params)
        k3 = dynamics_batch(x + 0.5 * h * k2, u, params)
        k4 = dynamics_batch(x + h * k3, u, params)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _rowmul(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """x @ m.T row by row (einsum: each row's rounding independent of the row count)."""
    return np.einsum("ij,kj->ik", x, m)


def _quad(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """||x_i||_M^2 per row."""
    return np.einsum("ij,jk,ik->i", x, m, x)


def kalman_covariances(a: np.ndarray, w: np.ndarray, c: np.ndarray, v1: np.ndarray,
                       v2: np.ndarray, x0: np.ndarray, modes: np.ndarray,
                       wait: int) -> np.ndarray:
    """tr(Pi_k), k = 0..K, of eqs. (18)-(19) for mode paths ``modes`` (runs, K), 1-based.

    Vectorised over runs (the recursion depends on the modes only). Returns (runs, K+1).
    """
    runs, steps = modes.shape
    out = np.empty((runs, steps + 1))
    pi = np.broadcast_to(x0, (runs,) + x0.shape).copy()
    out[:, 0] = np.trace(pi, axis1=1, axis2=2)
    m = chain.n_modes(wait)
    for k in range(steps):
        pi, _ = _covariance_step(pi, modes[:, k], m, a, w, c, v1, v2)
        out[:, k + 1] = np.trace(pi, axis1=1, axis2=2)
    return out


def _covariance_step(pi, r, m, a, w, c, v1, v2):
    """Pi_{k+1} of eq. (18) for all runs, and the Kalman gains G = Lt^-1 C Pi (so K_k = G')
    of the measuring runs: returns (Pi_next, [(mode, idx, G), ...]) by measuring mode."""
    filt = pi.copy()
    gains = []
    for mode, rr in ((1, v1), (m, v2)):
        idx = np.flatnonzero(r == mode)
        if idx.size == 0:
            continue
        p_ = pi[idx]
        cp = c @ p_                                   # C Pi       (k, b, n)
        lt = cp @ c.T + rr                            # eq. (19)  C Pi C' + R_r
        g = np.linalg.solve(lt, cp)                   # Lt^-1 C Pi = K_k'
        filt[idx] = p_ - np.swapaxes(cp, 1, 2) @ g    # Pi - Pi C' Lt^-1 C Pi
        gains.append((mode, idx, g))
    nxt = a @ filt @ a.T + w                          # eq. (18)
    return 0.5 * (nxt + np.swapaxes(nxt, 1, 2)), gains


def simulate_batch(inputs: SimulationInputs, tracker: Tracker, p: float, q: float,
                   alpha: float | np.ndarray, wait: int, draws: Draws, plant: str = "linear",
                   sampler=None) -> dict:
    """One policy on the runs of ``draws``, vectorised over runs. Returns a dict of the
    PolicyResult arrays (position, error, trace_cov, sensor, attack, cost).

    ``alpha``: a number or the true alpha_k per step (steps,) (a time-varying attacker,
    a_k = u_k < alpha_k). ``sampler``: instead of (p, q), an object whose
    ``sample(attack, u_switch, wait) -> (modes, extra)`` gives the mode path (e.g.
    :class:`adaptive.AdaptivePolicy`); its ``extra`` arrays (runs, ...) are returned too."""
    a, b, c = inputs.A, inputs.B, inputs.C
    steps = inputs.steps
    runs, n = draws.z0.shape
    m = chain.n_modes(wait)
    attack = draws.attack(alpha)
    extra = {}
    if sampler is None:
        modes = chain.sample_modes(p, q, wait, attack, draws.u_switch)
    else:
        modes, extra = sampler.sample(attack, draws.u_switch, wait)
    fw, f1, f2 = _factor(inputs.W), _factor(inputs.V1), _factor(inputs.V2)
    x = _rowmul(draws.z0, _factor(inputs.X0))
    xhat = np.zeros((runs, n))
    pi = np.broadcast_to(inputs.X0, (runs, n, n)).copy()
    position = np.empty((runs, steps + 1, 3))
    trace_cov = np.empty((runs, steps + 1))
    cost = np.zeros(runs)
    d = tracker.d
    for k in range(steps):
        position[:, k] = x[:, :3]
        trace_cov[:, k] = np.trace(pi, axis1=1, axis2=2)
        u = tracker.ff[k] - _rowmul(xhat, tracker.K)              # eq. (15)
        cost += _quad(x - d[k], inputs.Q) + _quad(u, inputs.R)
        pi_next, gains = _covariance_step(pi, modes[:, k], m, a, inputs.W, c,
                                          inputs.V1, inputs.V2)
        xf = xhat.copy()
        for mode, idx, g in gains:
            f = f1 if mode == 1 else f2
            y = _rowmul(x[idx], c) + _rowmul(draws.zv[idx, k], f)
            innov = y - _rowmul(xhat[idx], c)
            xf[idx] = xhat[idx] + np.einsum("bji,bj->bi", g, innov)  # x^ + K_k (y - C x^)
        xhat = _rowmul(xf, a) + _rowmul(u, b)                      # eq. (17)
        pi = pi_next
        noise = _rowmul(draws.zw[:, k], fw)
        if plant == "linear":
            x = _rowmul(x, a) + _rowmul(u, b) + noise              # eq. (1)
        else:  # a run that tumbles becomes NaN and is counted by summarize()
            with np.errstate(over="ignore", invalid="ignore"):
                x = nonlinear_step(x, u, inputs.params, inputs.sample_time) + noise
    position[:, steps] = x[:, :3]
    trace_cov[:, steps] = np.trace(pi, axis1=1, axis2=2)
    error = np.linalg.norm(position - d[None, :steps + 1, :3], axis=2)
    return dict(position=position, error=error, trace_cov=trace_cov,
                sensor=modes.astype(np.int8), attack=attack, cost=cost / steps, **extra)


def simulate_plain(inputs: SimulationInputs, p: float, q: float, alpha: float, wait: int,
                   draws: Draws, plant: str = "linear") -> dict:
    """The same closed loop one run and one step at a time with the textbook formulas
    (eqs. 15, 17-19 via :func:`control.tracking_input`): the yardstick of
    :func:`simulate_batch` for tests and benchmarks; never used by :func:`run_policies`."""
    a, b, c = inputs.A, inputs.B, inputs.C
    steps = inputs.steps
    runs, n = draws.z0.shape
    m = chain.n_modes(wait)
    s, ell, z = control.lqr_steady_state(a, b, inputs.Q, inputs.R)
    tracker = Tracker.build(inputs)  # for the (extended) reference and q only
    d, qff = tracker.d, tracker.qff
    attack = draws.attack(alpha)
    modes = chain.sample_modes(p, q, wait, attack, draws.u_switch)
    fw, fx0 = np.linalg.cholesky(inputs.W), _factor(inputs.X0)
    fr = {1: np.linalg.cholesky(inputs.V1), m: np.linalg.cholesky(inputs.V2)}
    rr = {1: inputs.V1, m: inputs.V2}
    out = dict(position=np.empty((runs, steps + 1, 3)), trace_cov=np.empty((runs, steps + 1)),
               cost=np.zeros(runs))
    for i in range(runs):
        x = fx0 @ draws.z0[i]
        xhat = np.zeros(n)
        pi = inputs.X0.copy()
        total = 0.0
        for k in range(steps):
            out["position"][i, k] = x[:3]
            out["trace_cov"][i, k] = np.trace(pi)
            u = control.tracking_input(xhat, d[k + 1], qff[k + 1], b, s, ell, a)
            e = x - d[k]
            total += e @ inputs.Q @ e + u @ inputs.R @ u
            r = int(modes[i, k])
            if r in rr:
                y = c @ x + fr[r] @ draws.zv[i, k]
                lt = c @ pi @ c.T + rr[r]                         # eq. (19)
                gain = pi @ c.T @ np.linalg.inv(lt)               # K_k
                xhat_next = a @ (xhat + gain @ (y - c @ xhat)) + b @ u            # eq. (17)
                pi = a @ pi @ a.T + inputs.W - a @ pi @ c.T @ np.linalg.inv(lt) @ c @ pi @ a.T  # eq. (18)
            else:
                xhat_next = a @ xhat + b @ u
                pi = a @ pi @ a.T + inputs.W
            pi = 0.5 * (pi + pi.T)
            xhat = xhat_next
            if plant == "linear":
                x = a @ x + b @ u + fw @ draws.zw[i, k]
            else:
                x = nonlinear_step(x[None], u[None], inputs.params,
                                   inputs.sample_time)[0] + fw @ draws.zw[i, k]
        out["position"][i, steps] = x[:3]
        out["trace_cov"][i, steps] = np.trace(pi)
        out["cost"][i] = total / steps
    out["error"] = np.linalg.norm(out["position"] - d[None, :steps + 1, :3], axis=2)
    out["sensor"] = modes.astype(np.int8)
    out["attack"] = attack
    return out


# --------------------------------------------------------------------------- driver


def _chunk_job(inputs: SimulationInputs, tracker: Tracker, policies: dict, alpha: float,
               wait: int, seed: int, runs: int, lo: int, hi: int, plant: str,
               parent_pid: int | None = None):
    if parent_pid is not None:  # in a worker: Ctrl-C is the parent's to handle
        from .parallel import quiet_worker

        quiet_worker(parent_pid)
    n, b = inputs.A.shape[0], inputs.C.shape[0]
    draws = draw_runs(seed, runs, range(lo, hi), n, b, inputs.steps)
    res = {name: (simulate_batch(inputs, tracker, pol[0], pol[1], alpha, wait, draws, plant)
                  if isinstance(pol, tuple) else
                  simulate_batch(inputs, tracker, np.nan, np.nan, alpha, wait, draws, plant,
                                 sampler=pol))
           for name, pol in policies.items()}
    return lo, hi, res


def run_policies(inputs: SimulationInputs, policies: dict[str, tuple[float, float]],
                 alpha: float, wait: int, runs: int, seed: int, plant: str = "linear",
                 n_jobs: int = 1, progress: Callable[[int], None] | None = None,
                 chunk_runs: int = CHUNK_RUNS,
                 alpha_true: np.ndarray | None = None) -> SimulationResult:
    """Monte Carlo of every policy {name: (p, q)} on the same ``runs`` runs.

    alpha: attack probability; wait: D; plant: "linear" (eq. 1) or "nonlinear"
    (eqs. 25-26); n_jobs: joblib workers over chunks of ``chunk_runs`` runs (results do
    not depend on it); progress: called in this process as progress(k) each time k more
    runs (all policies) are done, k summing to ``runs``.
    Defences (issue 13): a policy may be a mode sampler instead of (p, q) (see
    :func:`simulate_batch`; reported p, q, J_bound are NaN, its extra arrays land in
    PolicyResult.extra); ``alpha_true`` (steps,): the true alpha per step (a time-varying
    attacker); ``alpha`` is then only the design alpha, and J_bound is NaN unless
    alpha_true is constant.
    """
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    if runs < 1:
        raise ValueError("runs must be >= 1")
    if not policies:
        raise ValueError("no policies given")
    samplers = {str(k): v for k, v in policies.items() if hasattr(v, "sample")}
    for name, pol in policies.items():
        if name in samplers:
            continue
        p, q = pol
        if not (0 <= p <= 1 and 0 <= q <= 1) or p + q == 0:
            raise ValueError(f"policy {name!r}: need 0 <= p, q <= 1 and p + q > 0, got ({p}, {q})")
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    wait = int(wait)
    if wait < 0:
        raise ValueError("wait must be >= 0")
    policies = {str(k): (v if str(k) in samplers else (float(v[0]), float(v[1])))
                for k, v in policies.items()}
    steps = inputs.steps
    attack_alpha: float | np.ndarray = float(alpha)
    if alpha_true is not None:
        alpha_true = np.asarray(alpha_true, dtype=float)
        if alpha_true.shape != (steps,) or np.any((alpha_true < 0) | (alpha_true > 1)):
            raise ValueError(f"alpha_true must be ({steps},) values in [0, 1]")
        attack_alpha = alpha_true
    tracker = Tracker.build(inputs)
    out = {name: dict(position=np.empty((runs, steps + 1, 3)), error=np.empty((runs, steps + 1)),
                      trace_cov=np.empty((runs, steps + 1)),
                      sensor=np.empty((runs, steps), np.int8),
                      attack=np.empty((runs, steps), bool), cost=np.empty(runs))
           for name in policies}
    bounds = [(lo, min(lo + chunk_runs, runs)) for lo in range(0, runs, chunk_runs)]
    args = (inputs, tracker, policies, attack_alpha, wait, int(seed), runs)
    from .parallel import run_in_process

    if run_in_process(n_jobs, len(bounds)):
        results = (_chunk_job(*args, lo, hi, plant) for lo, hi in bounds)
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            delayed(_chunk_job)(*args, lo, hi, plant, os.getpid()) for lo, hi in bounds)
    extra = {name: {} for name in policies}
    for lo, hi, res in results:
        for name, arrays in res.items():
            for key, val in arrays.items():
                if key not in out[name]:  # a sampler's own arrays
                    extra[name].setdefault(key, np.empty((runs,) + val.shape[1:], val.dtype))
                    extra[name][key][lo:hi] = val
                    continue
                out[name][key][lo:hi] = val
        if progress is not None:
            progress(hi - lo)
    names = list(policies)
    fixed = [k for k in names if k not in samplers]
    jb = dict.fromkeys(names, float("nan"))
    constant = alpha_true is None or np.all(alpha_true == alpha_true[0])
    if fixed and constant:
        alpha_b = float(alpha) if alpha_true is None else float(alpha_true[0])
        jf = bound.j_est_points(inputs.problem, wait, alpha_b, np.array([policies[k][0] for k in fixed]),
                                np.array([policies[k][1] for k in fixed]))
        jb.update({k: float(v) for k, v in zip(fixed, jf)})
    pol = {name: PolicyResult(p=float("nan") if name in samplers else policies[name][0],
                              q=float("nan") if name in samplers else policies[name][1],
                              J_bound=jb[name], extra=extra[name], **out[name])
           for name in names}
    time = np.arange(steps + 1) * inputs.sample_time
    return SimulationResult(time=time, reference=tracker.d[:steps + 1, :3].copy(), policies=pol,
                            alpha=float(alpha), wait=wait, plant=plant, seed=int(seed),
                            alpha_true=alpha_true)


# --------------------------------------------------------------------------- summary


def summarize(result: SimulationResult, settle_time: float = SETTLE_TIME) -> list[dict]:
    """Per policy: RMS position error over the run and for t >= settle_time, mean cost
    with a 95 % t confidence interval, the steady-state mean of tr(Pi_k) (over runs and
    the second half of the steps, with its Monte Carlo standard error over runs) and
    J_bound = J_est(p, q) (eq. 22), and the number of runs whose state diverged (NaN or
    inf, possible on the nonlinear plant; the error statistics then are NaN)."""
    from scipy import stats

    rows = []
    steps = len(result.time) - 1
    late = result.time >= settle_time - 1e-9
    for name, pr in result.policies.items():
        runs = pr.cost.shape[0]
        mean = float(np.mean(pr.cost))
        if runs > 1:
            half = float(stats.t.ppf(0.975, runs - 1) * np.std(pr.cost, ddof=1) / math.sqrt(runs))
        else:
            half = float("nan")
        ss = pr.trace_cov[:, steps // 2 + 1:] if steps >= 2 else pr.trace_cov
        per_run = ss.mean(axis=1)
        ss_se = float(np.std(per_run, ddof=1) / math.sqrt(runs)) if runs > 1 else float("nan")
        rows.append(dict(
            policy=name, p=pr.p, q=pr.q,
            rms_error=float(np.sqrt(np.mean(pr.error ** 2))),
            rms_error_settled=float(np.sqrt(np.mean(pr.error[:, late] ** 2))) if late.any() else float("nan"),
            cost_mean=mean, cost_ci95=(mean - half, mean + half),
            trace_cov_ss=float(per_run.mean()), trace_cov_ss_se=ss_se,
            J_bound=pr.J_bound,
            ratio_to_bound=float(per_run.mean() / pr.J_bound) if np.isfinite(pr.J_bound) else 0.0,
            diverged_runs=int(np.sum(~np.all(np.isfinite(pr.error), axis=1))),
        ))
    return rows
