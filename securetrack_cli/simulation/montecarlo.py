"""Closed-loop Monte Carlo of the LQG tracker under jamming (paper V-C; issue 11's general
scenario).

Pure numerics: arrays in, arrays out (no files, no configuration parsing).

Per run: the plant (linear, eq. 1, for any :class:`scenario.Plant`, or the nonlinear rigid
body of eqs. 25-26 for the quadrotor), the sensor-selection chain and the jam sequence
(:func:`chain.sample_phases`, :func:`chain.sample_jam`), the measurements of each step's
*pattern* (below), the time-varying Kalman filter of eqs. (17)-(19) that knows the pattern
(a missing measurement is C_r = 0 exactly), and the tracker of eq. (15) with the
feed-forward of eq. (11) (:mod:`control`).

Sensors and modes
-----------------
The selectable sensors S1..SN (:attr:`scenario.System.selectable`) have waits w_i (S2's is
the ``wait`` argument, the paper's D): while S_i is in use it spends phases 0..w_i and
measures at phase w_i only; then the switching matrix P (N, N) picks the next sensor
(choosing S_i again restarts its cycle). The jam state a_k (Bernoulli i.i.d. or the
bursty two-state chain) evolves at every step whichever sensor is in use. A step measures
the active sensor's rows if it is at its measuring phase (none if jammed with ``loss``,
covariance x ``inflation`` if jammed with ``noise``) stacked with every always-on sensor's
rows (each also affected by the jam per its ``jam``). The step's *mode* r_k (1-based,
``sensor`` in the results) is its index in :func:`chain.chain_modes`: the phases in order
S1 phases 0..w_1, S2 phases 0..w_2, ...; a phase gets two numbers (clear, then jammed)
if its measurement depends on the jam state or the jam is bursty. For the paper (GPS: wait 0, jam loss; camera: wait D, unjammed) this is
exactly eq. (5)'s numbering: 1 = GPS, 2 = GPS jammed, 3..D+3 = camera, D+3 measuring.

Conventions
-----------
* x^(k) is the one-step predictor based on I_k = {y_0^{k-1}, r_0^{k-1}, ...} (Section IV):
  x^(0) = 0, Pi_0 = X0; u(k) uses x^(k); then y(k) updates it and eq. (17) predicts
  x^(k+1) = A [x^(k) + K_k (y(k) - C_r x^(k))] + B u(k) with Pi_{k+1} of eq. (18).
  trace_cov[k] = tr(Pi_k), the quantity bounded by J_est = tr(Pibar) (eqs. 20-22).
* The circle is tracked on the reference states (default x, y, z); a state named
  ``v<name>`` (vx for x) follows the circle's velocity; ``position`` holds the reference
  states. The quadrotor's linear state is the deviation from hover at the origin, which is
  the full state (hover is 0 except the thrust). The nonlinear plant gets T = m g + u_T
  and the torques u_tau, held over a sample and integrated by fixed-step RK4
  (``NONLINEAR_SUBSTEPS`` substeps); the process noise w(k) is added at the sample
  instants, as in eq. (1).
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
(driving a_k), switch uniforms (steps) (the sensor switches), process noise (steps, n)
standard normal (w = W^{1/2} z), measurement noise (steps, b_max) standard normal, drawn
for every step whether or not it is used. Measurement noise columns: 0..b_sel-1 serve the
active selectable sensor (its first b_i rows; b_sel = the largest b_i), then each
always-on sensor in list order at a fixed offset; a step's noise is R_r^{1/2} applied to
the columns of its rows, so every policy sees the same draws. Runs are processed in fixed
chunks of ``CHUNK_RUNS``; the closed loop runs in a compiled kernel
(:mod:`simkernel`) that computes each run on its own, so the results do not depend on
``n_jobs`` (bit for bit) nor on the chunking.

Speed: the filter's covariance is block diagonal over the connected components of the
states coupled by A, W, X0 and the sensors (the quadrotor: x-pitch, y-roll, z, yaw), and
every sensor reads states by name; the kernel works block by block on sparse A and C_r.
:func:`simulate_plain` is the textbook yardstick (benchmarks/bench_simulate.py).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..bound import solve as bound
from ..model import chain
from . import tracker as control
from ..model.quadrotor import QuadrotorParams
from ..model.system import Plant, Sensor, System

#: Runs per work unit (a joblib task); fixed so the partition never depends on n_jobs.
CHUNK_RUNS = 125
#: RK4 substeps per sample of the nonlinear plant.
NONLINEAR_SUBSTEPS = 4
#: The position error statistics "after the transient" start at this time [s].
SETTLE_TIME = 10.0
PLANTS = ("linear", "nonlinear")
#: The quadrotor's circle is tracked on these states by default.
DEFAULT_REFERENCE_STATES = ("x", "y", "z")


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True, eq=False)
class SimulationInputs:
    """Everything numeric a simulation needs.

    plant: x+ = A x + B u + w (eq. 1), A (n, n), B (n, l), its sample time and state
    names (and the quadrotor's parameters for the nonlinear plant); system: A, W (n, n) > 0,
    the sensors and the attacker (eqs. 2-6); X0 (n, n) >= 0: initial covariance;
    Q (n, n) > 0, R (l, l) > 0: the weights of eq. (7); reference_states: the 2 or 3 states
    the circle is flown on; center (as many coordinates), radius [m], period [s]: the
    circular reference; duration [s].
    """

    plant: Plant
    system: System
    X0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    reference_states: tuple[str, ...] = DEFAULT_REFERENCE_STATES
    center: tuple[float, ...] = (0.0, 0.0, 30.0)
    radius: float = 30.0
    period: float = 60.0
    duration: float = 60.0

    def __post_init__(self) -> None:
        for name in ("X0", "Q", "R"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        states = tuple(str(s) for s in self.reference_states)
        object.__setattr__(self, "reference_states", states)
        n, l = self.plant.a.shape[0], self.plant.b.shape[1]
        if self.system.a.shape != (n, n) or not np.array_equal(self.system.a, self.plant.a):
            raise ValueError("the system's A must be the plant's A")
        for name, shape in {"X0": (n, n), "Q": (n, n), "R": (l, l)}.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected {shape}")
        unknown = [s for s in states if s not in self.plant.states]
        if unknown or len(set(states)) != len(states) or len(states) not in (2, 3):
            raise ValueError(f"reference states {list(states)}: need 2 or 3 distinct names of "
                             f"the plant's states {list(self.plant.states)}")
        center = tuple(float(c) for c in self.center)
        if len(center) < len(states):
            raise ValueError(f"center needs {len(states)} coordinates, got {len(center)}")
        object.__setattr__(self, "center", center[:len(states)])
        if not (self.duration > 0 and self.plant.sample_time > 0 and self.period > 0):
            raise ValueError("duration, sample_time and period must be positive")
        params = self.plant.quadrotor
        if params is not None and abs(self.sample_time - params.sample_time) > 1e-12 * self.sample_time:
            raise ValueError(f"sample_time {self.sample_time} differs from the model's "
                             f"{params.sample_time} (A, B are discretised at the latter)")

    # ---- views
    @property
    def A(self) -> np.ndarray:  # noqa: N802 (the paper's names)
        return self.plant.a

    @property
    def B(self) -> np.ndarray:  # noqa: N802
        return self.plant.b

    @property
    def W(self) -> np.ndarray:  # noqa: N802
        return self.system.w

    @property
    def sample_time(self) -> float:
        return float(self.plant.sample_time)

    @property
    def params(self) -> QuadrotorParams | None:
        """The quadrotor (for the nonlinear plant), or None for a generic plant."""
        return self.plant.quadrotor

    @property
    def steps(self) -> int:
        """Number of control steps, round(duration / sample_time)."""
        return int(round(self.duration / self.sample_time))

    @property
    def position_index(self) -> tuple[int, ...]:
        """Indices of the reference states (the circle's coordinates)."""
        return tuple(self.plant.states.index(s) for s in self.reference_states)

    @property
    def velocity_index(self) -> tuple[int | None, ...]:
        """Index of the state ``v<name>`` of each reference state, or None."""
        names = self.plant.states
        return tuple(names.index("v" + s) if "v" + s in names else None
                     for s in self.reference_states)

    # ---- constructors
    @classmethod
    def from_matrices(cls, A, B, C, W, V1, V2, X0, Q, R,  # noqa: N803
                      params: QuadrotorParams | None = None, sample_time: float = 0.1,
                      states: tuple[str, ...] | None = None, **kw) -> "SimulationInputs":
        """The paper's structure (GPS jammed with loss, camera, both reading C) on the
        quadrotor (``params``, default :class:`QuadrotorParams`) if A is 12 x 12 and no
        ``states`` are given, else on a generic plant with ``states`` (x1..xn)."""
        a = np.asarray(A, dtype=float)
        n = a.shape[0]
        if states is None and n == 12:
            from ..model.quadrotor import STATE_NAMES

            params = params or QuadrotorParams()
            plant = Plant(a, B, sample_time, STATE_NAMES, quadrotor=params)
        else:
            names = tuple(states) if states is not None else tuple(f"x{i + 1}" for i in range(n))
            plant = Plant(a, B, sample_time, names, quadrotor=params)
        return cls(plant, System.paper(a, W, C, V1, V2), X0, Q, R, **kw)

    @classmethod
    def from_scenario(cls, scenario) -> "SimulationInputs":
        """Build from a ``Scenario``: its plant and system (``scenario.plant()``,
        ``scenario.system()``), X0 (``scenario.matrices()["X0"]``) and
        ``scenario.simulation`` (center, radius, period, duration, Q, R, states)."""
        mats = scenario.matrices()
        sim = scenario.simulation
        if callable(getattr(scenario, "plant", None)):
            plant = scenario.plant()
            system = scenario.system()
        else:  # a scenario without the general keys (before issue 11's config)
            from ..model.quadrotor import STATE_NAMES

            params = scenario.model.params()
            plant = Plant(mats["A"], mats["B"], params.sample_time, STATE_NAMES, quadrotor=params)
            system = System.paper(mats["A"], mats["W"], mats["C"], mats["V1"], mats["V2"])
        if callable(getattr(scenario, "reference_states", None)):   # indices; a UserError
            states = tuple(plant.states[i] for i in scenario.reference_states())  # if missing
        else:
            states = tuple(getattr(sim, "states", None) or DEFAULT_REFERENCE_STATES)
        return cls(plant, system, mats["X0"], np.asarray(sim.Q), np.asarray(sim.R),
                   reference_states=states, center=tuple(sim.center), radius=float(sim.radius),
                   period=float(sim.period), duration=float(sim.duration))


@dataclass(frozen=True, eq=False)
class Pattern:
    """One mode's measurement: stacked C_r (b_r, n), R_r (b_r, b_r), F_r with
    F_r F_r' = R_r, and the columns of the noise draws its rows use (None: all)."""

    c: np.ndarray
    r: np.ndarray
    f: np.ndarray
    columns: np.ndarray | None


@dataclass(frozen=True, eq=False)
class SensorLayout:
    """The modes of a system for one wait: ``code[s][phase, a]`` is the 1-based mode of
    selectable sensor s at ``phase`` with jam state a; ``patterns[r]`` the measurement of
    mode r (only modes that measure something); ``n_modes``; ``b_max`` noise columns."""

    waits: tuple[int, ...]
    code: tuple[np.ndarray, ...]
    patterns: dict
    n_modes: int
    b_max: int

    @classmethod
    def build(cls, system: System, wait: int) -> "SensorLayout":
        waits = system.waits(wait)
        sel = [system.sensors[i] for i in system.selectable]
        always = [system.sensors[i] for i in system.always_on]
        b_sel = max(s.rows for s in sel)
        offsets, off = [], b_sel
        for s in always:
            offsets.append(off)
            off += s.rows
        b_max = off
        inflation = float(system.attack.inflation)

        def rows(sensor: Sensor, jammed: bool, first: int):
            if jammed and sensor.jam == "loss":
                return None
            r = sensor.noise * inflation if (jammed and sensor.jam == "noise") else sensor.noise
            return sensor.c, r, np.arange(first, first + sensor.rows)

        def pattern(s: int, measuring: bool, jammed: bool):
            parts = []
            if measuring:
                parts.append(rows(sel[s], jammed, 0))
            parts += [rows(a, jammed, o) for a, o in zip(always, offsets)]
            parts = [p for p in parts if p is not None]
            if not parts:
                return None
            c = np.vstack([p[0] for p in parts])
            r = _block_diag([p[1] for p in parts])
            cols = np.concatenate([p[2] for p in parts])
            full = cols.size == b_max and np.array_equal(cols, np.arange(b_max))
            return Pattern(c, r, _factor(r), None if full else cols)

        codes, patterns, nxt = [], {}, 1
        jam_always = any(a.jam != "none" for a in always)
        bursty = system.attack.model == "bursty"
        for s, w in enumerate(waits):
            table = np.empty((w + 1, 2), dtype=np.int64)
            for ph in range(w + 1):
                measuring = ph == w
                jam_matters = bursty or jam_always or (measuring and sel[s].jam != "none")
                for a in ((False, True) if jam_matters else (False,)):
                    pat = pattern(s, measuring, a)
                    if pat is not None:
                        patterns[nxt] = pat
                    table[ph, int(a)] = nxt
                    nxt += 1
                if not jam_matters:
                    table[ph, 1] = table[ph, 0]
            codes.append(table)
        return cls(tuple(waits), tuple(codes), patterns, nxt - 1, b_max)

    def modes(self, sensor: np.ndarray, phase: np.ndarray, jam: np.ndarray) -> np.ndarray:
        """Mode paths r (runs, K), 1-based, from sensor (0-based), phase, jam paths."""
        out = np.empty(sensor.shape, dtype=np.int64)
        a = jam.astype(np.int64)
        for s, table in enumerate(self.code):
            on = sensor == s
            out[on] = table[phase[on], a[on]]
        return out


def _block_diag(blocks) -> np.ndarray:
    if len(blocks) == 1:
        return np.array(blocks[0], dtype=float)
    import scipy.linalg

    return scipy.linalg.block_diag(*blocks)


def as_policy(policy, n_sensors: int) -> np.ndarray:
    """A switching matrix P (N, N) from a matrix or, for N = 2, a (p, q) pair
    (P = [[1 - p, p], [q, 1 - q]], eq. 5). Checks entries in [0, 1], rows summing to 1
    and a unique closed class (else the stationary law is not unique, e.g. p = q = 0)."""
    arr = np.asarray(policy, dtype=float)
    if arr.shape == (2,):
        if n_sensors != 2:
            raise ValueError(f"a (p, q) policy needs 2 selectable sensors, the system has {n_sensors}")
        p, q = float(arr[0]), float(arr[1])
        if not (0 <= p <= 1 and 0 <= q <= 1) or p + q == 0:
            raise ValueError(f"need 0 <= p, q <= 1 and p + q > 0, got ({p}, {q})")
        return np.array([[1.0 - p, p], [q, 1.0 - q]])
    if arr.shape != (n_sensors, n_sensors):
        raise ValueError(f"policy must be {n_sensors} x {n_sensors}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 1:
        raise ValueError("policy entries must be in [0, 1]")
    if np.max(np.abs(arr.sum(axis=1) - 1.0)) > 1e-9:
        raise ValueError(f"policy rows must sum to 1, got {arr.sum(axis=1)}")
    if not chain.unique_stationary(arr):
        raise ValueError("policy has more than one closed class of sensors: no unique "
                         "stationary distribution")
    return arr.copy()


@dataclass(frozen=True, eq=False)
class PolicyResult:
    """One policy's Monte Carlo. Arrays over runs; k = 0..steps for states, 0..steps-1
    for the chain. ``J_bound`` = J_est of eq. (22) for this policy (+inf if the bound
    diverges). ``policy`` the switching
    matrix P (N, N); p = P[0, 1], q = P[1, 0] for N = 2 (else NaN)."""

    p: float
    q: float
    J_bound: float
    position: np.ndarray   # (runs, steps+1, n_ref) the reference states
    error: np.ndarray      # (runs, steps+1) ||position - reference position||
    trace_cov: np.ndarray  # (runs, steps+1) tr(Pi_k), eq. (18)
    sensor: np.ndarray     # (runs, steps) int8, the mode r_k (1-based; see module doc)
    attack: np.ndarray     # (runs, steps) bool, a_k
    cost: np.ndarray       # (runs,) eq. (7) for one run
    policy: np.ndarray | None = None
    extra: dict = field(default_factory=dict)  # a mode sampler's own arrays (adaptive.py)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """time (steps+1,) [s]; reference (steps+1, n_ref) positions d_k; policies by name."""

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
    zv: np.ndarray      # (runs, steps, b_max)

    def attack(self, alpha: float, memory: float = 0.0) -> np.ndarray:
        """The jam sequence a_k (runs, steps): :func:`chain.sample_jam`."""
        return chain.sample_jam(self.u_attack, alpha, memory)


def draw_runs(seed: int, runs: int, indices, n: int, b: int, steps: int) -> Draws:
    """The draws of runs ``indices`` (of ``runs``) from their own spawned generators;
    ``b`` is the number of measurement-noise columns (:attr:`SensorLayout.b_max`)."""
    children = np.random.SeedSequence(seed).spawn(runs)
    indices = list(indices)
    m = len(indices)
    z0, ua, us = np.empty((m, n)), np.empty((m, steps)), np.empty((m, steps))
    zw, zv = np.empty((m, steps, n)), np.empty((m, steps, b))
    for row, i in enumerate(indices):   # filled in place: the same numbers as fresh arrays
        rng = np.random.default_rng(children[i])
        rng.standard_normal(out=z0[row])
        rng.random(out=ua[row])
        rng.random(out=us[row])
        rng.standard_normal(out=zw[row])
        rng.standard_normal(out=zv[row])
    return Draws(z0, ua, us, zw, zv)


def sample_modes(inputs: SimulationInputs, layout: SensorLayout, policy: np.ndarray,
                 alpha: float, draws: Draws) -> tuple[np.ndarray, np.ndarray]:
    """(modes r (runs, steps) 1-based, jam a (runs, steps) bool) of one policy P (N, N)
    on ``draws``: the jam chain from the attack uniforms, the phases from the switch
    uniforms (common random numbers: the jam path is the same for every policy)."""
    jam = draws.attack(alpha, inputs.system.attack.memory)
    sensor, phase = chain.sample_phases(policy, layout.waits, draws.u_switch)
    return layout.modes(sensor, phase, jam), jam


def scheduled_attack(u_attack: np.ndarray, alpha_true: np.ndarray,
                     memory: float = 0.0) -> np.ndarray:
    """The jam sequence a_k (runs, steps) of a time-varying attacker with true jam rate
    alpha_true[k] (issue 13), from the same uniforms as :func:`chain.sample_jam`: Bernoulli
    a_k = u_k < alpha_k; bursty a_k = u_k < alpha_k + c (1 - alpha_k) after a jammed step,
    u_k < alpha_k (1 - c) after a clear one (a_0 = u_0 < alpha_0)."""
    alpha_true = np.asarray(alpha_true, dtype=float)
    if memory == 0.0:
        return u_attack < alpha_true[None, :]
    out = np.empty(u_attack.shape, dtype=bool)
    out[:, 0] = u_attack[:, 0] < alpha_true[0]
    for k in range(1, u_attack.shape[1]):
        a = alpha_true[k]
        out[:, k] = u_attack[:, k] < np.where(out[:, k - 1], a + memory * (1 - a),
                                              a * (1 - memory))
    return out


def sample_modes_compiled(inputs: SimulationInputs, layout: SensorLayout, policy: np.ndarray,
                          alpha: float, draws: Draws) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_modes` in the compiled kernel (:func:`simkernel.sample_paths`): the
    same paths, one run at a time, without holding the GIL."""
    from .kernel import sample_paths

    memory = float(inputs.system.attack.memory)
    alpha = float(alpha)
    targets, thresholds = chain.switch_thresholds(policy)
    waits = np.asarray(layout.waits, dtype=np.int64)
    code = np.zeros((len(layout.code), int(waits.max()) + 1, 2), dtype=np.int64)
    for s, table in enumerate(layout.code):
        code[s, :table.shape[0]] = table
    runs, steps = draws.u_attack.shape
    modes = np.empty((runs, steps), dtype=np.int64)
    jam = np.empty((runs, steps), dtype=np.bool_)
    sample_paths(np.ascontiguousarray(draws.u_attack), np.ascontiguousarray(draws.u_switch),
                 alpha, alpha + memory * (1.0 - alpha), alpha * (1.0 - memory),
                 np.ascontiguousarray(targets), np.ascontiguousarray(thresholds), waits, code,
                 modes, jam)
    return modes, jam


def _mode_dtype(n_modes: int):
    return np.int8 if n_modes < 127 else np.int16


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
        d_ext = control.circle_on_states(inputs.center, inputs.radius, inputs.period,
                                         inputs.sample_time, steps + extra, a.shape[0],
                                         inputs.position_index, inputs.velocity_index)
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


def paper_layout(c: np.ndarray, v1: np.ndarray, v2: np.ndarray, wait: int) -> SensorLayout:
    """The layout of the paper's two sensors (GPS: jam loss, camera with wait D, one C)."""
    a = np.zeros((c.shape[1], c.shape[1]))
    return SensorLayout.build(System.paper(a, np.eye(c.shape[1]), c, v1, v2), wait)


def kalman_covariances(a: np.ndarray, w: np.ndarray, c: np.ndarray, v1: np.ndarray,
                       v2: np.ndarray, x0: np.ndarray, modes: np.ndarray,
                       wait: int) -> np.ndarray:
    """tr(Pi_k), k = 0..K, of eqs. (18)-(19) for paper mode paths ``modes`` (runs, K),
    1-based (eq. 5's numbering). Returns (runs, K+1). See :func:`filter_covariances`."""
    return filter_covariances(a, w, x0, modes, paper_layout(c, v1, v2, wait))


def filter_covariances(a: np.ndarray, w: np.ndarray, x0: np.ndarray, modes: np.ndarray,
                       layout: SensorLayout) -> np.ndarray:
    """tr(Pi_k), k = 0..K, of eqs. (18)-(19) for mode paths ``modes`` (runs, K) of
    ``layout``. Vectorised over runs (the recursion depends on the modes only)."""
    runs, steps = modes.shape
    out = np.empty((runs, steps + 1))
    pi = np.broadcast_to(x0, (runs,) + x0.shape).copy()
    out[:, 0] = np.trace(pi, axis1=1, axis2=2)
    for k in range(steps):
        pi, _ = _covariance_step(pi, modes[:, k], layout.patterns, a, w)
        out[:, k + 1] = np.trace(pi, axis1=1, axis2=2)
    return out


def _covariance_step(pi, r, patterns, a, w):
    """Pi_{k+1} of eq. (18) for all runs, and the Kalman gains G = Lt^-1 C_r Pi (so
    K_k = G') of the measuring runs: returns (Pi_next, [(pattern, idx, G), ...]) by mode."""
    filt = pi.copy()
    gains = []
    for mode, pat in patterns.items():
        idx = np.flatnonzero(r == mode)
        if idx.size == 0:
            continue
        p_ = pi[idx]
        cp = pat.c @ p_                               # C Pi       (k, b, n)
        lt = cp @ pat.c.T + pat.r                     # eq. (19)  C Pi C' + R_r
        g = np.linalg.solve(lt, cp)                   # Lt^-1 C Pi = K_k'
        filt[idx] = p_ - np.swapaxes(cp, 1, 2) @ g    # Pi - Pi C' Lt^-1 C Pi
        gains.append((pat, idx, g))
    nxt = a @ filt @ a.T + w                          # eq. (18)
    return 0.5 * (nxt + np.swapaxes(nxt, 1, 2)), gains


def _check_plant(inputs: SimulationInputs, plant: str) -> None:
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    if plant == "nonlinear" and inputs.params is None:
        raise ValueError("the nonlinear plant exists only for the quadrotor (eqs. 25-26); "
                         "this scenario's plant is a linear model: use plant 'linear'")


@dataclass(frozen=True, eq=False)
class _Compiled:
    """A layout and inputs prepared for :func:`simkernel.run_steps`: states permuted into
    the blocks of the covariance (``perm``; ``blo``, ``bhi``), every matrix permuted alike,
    the patterns' rows grouped by block, sparse matrices as CSR."""

    perm: np.ndarray
    args: tuple          # the constant arguments after d, in run_steps' order
    x0_factor: np.ndarray
    fw: np.ndarray
    pos: np.ndarray

    @classmethod
    def build(cls, inputs: SimulationInputs, tracker: Tracker, layout: SensorLayout) -> "_Compiled":
        from .kernel import csr

        n = inputs.A.shape[0]
        codes = sorted(layout.patterns)
        pats = [layout.patterns[c] for c in codes]
        blocks = _covariance_blocks(n, [inputs.A, inputs.W, inputs.X0], pats)
        perm = np.concatenate(blocks)
        iperm = np.argsort(perm)
        blo = np.cumsum([0] + [len(b) for b in blocks[:-1]]).astype(np.int64)
        bhi = (blo + [len(b) for b in blocks]).astype(np.int64)
        block_of = np.empty(n, dtype=np.int64)
        for j, blk in enumerate(blocks):
            block_of[blk] = j
        sq = lambda m: np.ascontiguousarray(np.asarray(m, dtype=float)[perm][:, perm])  # noqa: E731
        n_pat = max(len(pats), 1)
        bmax = max([1] + [p.c.shape[0] for p in pats])
        mode_pat = np.full(layout.n_modes + 1, -1, dtype=np.int64)
        rptr = np.zeros((n_pat, len(blocks) + 1), dtype=np.int64)
        rpat = np.zeros((n_pat, bmax, bmax))
        fpat = np.zeros((n_pat, bmax, layout.b_max))
        cols = np.zeros((n_pat, layout.b_max), dtype=np.int64)
        sparse = []
        for k, (code, pat) in enumerate(zip(codes, pats)):
            m = pat.c.shape[0]
            mode_pat[code] = k
            c = pat.c[:, perm]
            row_block = np.array([block_of[np.flatnonzero(pat.c[r])].min()
                                  if np.any(pat.c[r]) else 0 for r in range(m)])
            order = np.argsort(row_block, kind="stable")
            rptr[k] = np.searchsorted(row_block[order], np.arange(len(blocks) + 1))
            sparse.append(csr(c[order]))
            rpat[k, :m, :m] = pat.r[order][:, order]
            cz = np.arange(m) if pat.columns is None else pat.columns
            fpat[k, :m, :m] = pat.f[order]
            cols[k, :m] = cz
        nnz = max([1] + [s[1].size for s in sparse])
        c_ptr = np.zeros((n_pat, bmax + 1), dtype=np.int64)
        c_idx = np.zeros((n_pat, nnz), dtype=np.int64)
        c_val = np.zeros((n_pat, nnz))
        for k, (ptr, idx, val) in enumerate(sparse):
            c_ptr[k, :ptr.size] = ptr
            c_ptr[k, ptr.size:] = ptr[-1]
            c_idx[k, :idx.size] = idx
            c_val[k, :val.size] = val
        fw = _factor(inputs.W)
        args = (np.ascontiguousarray(tracker.K[:, perm]), *csr(sq(inputs.Q)),
                np.ascontiguousarray(inputs.R, dtype=float),
                *csr(np.asarray(inputs.B)[perm]), *csr(sq(inputs.A)), sq(inputs.W),
                *csr(fw[perm]), blo, bhi, mode_pat, rptr, c_ptr, c_idx, c_val, rpat, fpat,
                cols)
        pos = iperm[list(inputs.position_index)].astype(np.int64)
        return cls(perm, args, _factor(inputs.X0), fw, pos)


def _covariance_blocks(n: int, matrices, patterns) -> list[np.ndarray]:
    """The connected components of the states coupled by A, W, X0 (nonzero entries) and
    by each pattern (the states one C_r row reads; rows correlated through R_r): the
    filter's covariance stays block diagonal over them. Sorted lists of state indices."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(group) -> None:
        group = [int(g) for g in group]
        for g in group[1:]:
            ri, rj = find(group[0]), find(g)
            if ri != rj:
                parent[rj] = ri

    for m in matrices:
        for i, j in zip(*np.nonzero(np.asarray(m))):
            union((i, j))
    for pat in patterns:
        support = [np.flatnonzero(row) for row in pat.c]
        for sup in support:
            union(sup)
        for r, s in zip(*np.nonzero(pat.r)):
            union(np.concatenate([support[r][:1], support[s][:1]]))
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted((np.array(g, dtype=np.int64) for g in groups.values()), key=lambda g: g[0])


def simulate_batch(inputs: SimulationInputs, tracker: Tracker, policy, alpha: float,
                   wait: int, draws: Draws, plant: str = "linear",
                   layout: SensorLayout | None = None,
                   alpha_true: np.ndarray | None = None) -> dict:
    """One policy (P (N, N), or (p, q) for N = 2) on the runs of ``draws``, in the compiled
    kernel :func:`simkernel.run_steps` (each run on its own). Returns a dict of the
    PolicyResult arrays (position, error, trace_cov, sensor, attack, cost).

    ``policy`` may also be a mode sampler (issue 13, e.g. :class:`adaptive.AdaptivePolicy`):
    an object whose ``sample(attack, u_switch, layout) -> (modes, extra)`` gives the mode path
    (eq. (5)'s numbering) from the same uniforms; its ``extra`` arrays (runs, ...) are
    returned too. ``alpha_true`` (steps,): the true jam rate per step (a time-varying
    attacker, :func:`scheduled_attack`); ``alpha`` is then not used for the draws."""
    from . import kernel as simkernel

    _check_plant(inputs, plant)
    layout = layout or SensorLayout.build(inputs.system, wait)
    comp = _Compiled.build(inputs, tracker, layout)
    steps = inputs.steps
    runs, n = draws.z0.shape
    extra: dict = {}
    if hasattr(policy, "sample") or alpha_true is not None:
        memory = float(inputs.system.attack.memory)
        attack = (draws.attack(alpha, memory) if alpha_true is None
                  else scheduled_attack(draws.u_attack, alpha_true, memory))
        if hasattr(policy, "sample"):
            modes, extra = policy.sample(attack, draws.u_switch, layout)
        else:
            sensor, phase = chain.sample_phases(as_policy(policy, inputs.system.n_selectable),
                                                layout.waits, draws.u_switch)
            modes = layout.modes(sensor, phase, attack)
    else:
        policy = as_policy(policy, inputs.system.n_selectable)
        modes, attack = sample_modes_compiled(inputs, layout, policy, alpha, draws)
    perm = comp.perm
    x = np.ascontiguousarray(_rowmul(draws.z0, comp.x0_factor)[:, perm])
    xhat = np.zeros((runs, n))
    pi = np.ascontiguousarray(np.broadcast_to(np.asarray(inputs.X0)[perm][:, perm], (runs, n, n)))
    position = np.empty((runs, steps + 1, comp.pos.size))
    trace_cov = np.empty((runs, steps + 1))
    cost = np.zeros(runs)
    u = np.zeros((runs, inputs.B.shape[1]))
    modes64 = np.ascontiguousarray(modes, dtype=np.int64)
    ff = np.ascontiguousarray(tracker.ff, dtype=float)
    d = np.ascontiguousarray(tracker.d[:, perm])
    zv = np.ascontiguousarray(draws.zv, dtype=float)
    zw = np.ascontiguousarray(draws.zw, dtype=float)
    run = simkernel.run_steps
    if plant == "linear":
        run(0, steps, modes64, pi, xhat, x, zv, zw, ff, d, *comp.args, comp.pos, True,
            trace_cov, position, cost, u)
    else:  # the kernel filters, numpy flies the rigid body; NaN runs are counted later
        iperm = np.argsort(perm)
        for k in range(steps):
            run(k, k + 1, modes64, pi, xhat, x, zv, zw, ff, d, *comp.args, comp.pos, False,
                trace_cov, position, cost, u)
            with np.errstate(over="ignore", invalid="ignore"):
                xo = nonlinear_step(x[:, iperm], u, inputs.params, inputs.sample_time) \
                    + _rowmul(zw[:, k], comp.fw)
            x = np.ascontiguousarray(xo[:, perm])
    position[:, steps] = x[:, comp.pos]
    trace_cov[:, steps] = np.trace(pi, axis1=1, axis2=2)
    error = np.linalg.norm(position - tracker.d[None, :steps + 1, list(inputs.position_index)],
                           axis=2)
    return dict(position=position, error=error, trace_cov=trace_cov,
                sensor=modes.astype(_mode_dtype(layout.n_modes)), attack=attack,
                cost=cost / steps, **extra)


def simulate_plain(inputs: SimulationInputs, policy, alpha: float, wait: int,
                   draws: Draws, plant: str = "linear") -> dict:
    """The same closed loop one run and one step at a time with the textbook formulas
    (eqs. 15, 17-19 via :func:`control.tracking_input`), its own sampling of the sensor
    chain and the jam chain (plain loops over the rules of the module docstring) and each
    mode's stacked C_r, R_r built here from the sensors: the yardstick of
    :func:`simulate_batch` for tests and benchmarks; never used by :func:`run_policies`."""
    _check_plant(inputs, plant)
    system = inputs.system
    P = as_policy(policy, system.n_selectable)
    waits = system.waits(wait)
    sel = [system.sensors[i] for i in system.selectable]
    always = [system.sensors[i] for i in system.always_on]
    b_sel = max(s.rows for s in sel)
    a, b = inputs.A, inputs.B
    steps = inputs.steps
    runs, n = draws.z0.shape
    pos = list(inputs.position_index)
    s, ell, z = control.lqr_steady_state(a, b, inputs.Q, inputs.R)
    tracker = Tracker.build(inputs)  # for the (extended) reference and q only
    d, qff = tracker.d, tracker.qff
    fw, fx0 = np.linalg.cholesky(inputs.W), _factor(inputs.X0)
    c_mem = system.attack.memory
    infl = system.attack.inflation
    layout = SensorLayout.build(system, wait)   # only to number the modes in the output
    out = dict(position=np.empty((runs, steps + 1, len(pos))),
               trace_cov=np.empty((runs, steps + 1)), cost=np.zeros(runs),
               sensor=np.empty((runs, steps), dtype=_mode_dtype(layout.n_modes)),
               attack=np.empty((runs, steps), dtype=bool))
    for i in range(runs):
        x = fx0 @ draws.z0[i]
        xhat = np.zeros(n)
        pi = inputs.X0.copy()
        total = 0.0
        cur, ph, jam = 0, 0, False
        for k in range(steps):
            # the chains: jam every step; the sensor moves after its measuring phase
            u_a, u_s = draws.u_attack[i, k], draws.u_switch[i, k]
            if k == 0:
                jam = u_a < alpha
            else:
                jam = u_a < (alpha + c_mem * (1 - alpha) if jam else alpha * (1 - c_mem))
                if ph == waits[cur]:
                    acc, nxt = 0.0, cur
                    for j in range(len(waits)):
                        if j == cur:
                            continue
                        acc += P[cur, j]
                        if u_s < acc:
                            nxt = j
                            break
                    cur, ph = nxt, 0
                else:
                    ph += 1
            out["attack"][i, k] = jam
            out["sensor"][i, k] = layout.code[cur][ph, int(jam)]
            out["position"][i, k] = x[pos]
            out["trace_cov"][i, k] = np.trace(pi)
            u = control.tracking_input(xhat, d[k + 1], qff[k + 1], b, s, ell, a)
            e = x - d[k]
            total += e @ inputs.Q @ e + u @ inputs.R @ u
            # this step's measurement: stacked rows of the active and always-on sensors
            cs, rs, vs = [], [], []
            active = [(sel[cur], 0)] if ph == waits[cur] else []
            offs = np.cumsum([b_sel] + [t.rows for t in always])
            for sensor, off in active + list(zip(always, offs)):
                if jam and sensor.jam == "loss":
                    continue
                r_s = sensor.noise * (infl if jam and sensor.jam == "noise" else 1.0)
                cs.append(sensor.c)
                rs.append(r_s)
                vs.append(np.linalg.cholesky(r_s) @ draws.zv[i, k, off:off + sensor.rows])
            if cs:
                c = np.vstack(cs)
                rr = _block_diag(rs)
                y = c @ x + np.concatenate(vs)
                lt = c @ pi @ c.T + rr                            # eq. (19)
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
        out["position"][i, steps] = x[pos]
        out["trace_cov"][i, steps] = np.trace(pi)
        out["cost"][i] = total / steps
    out["error"] = np.linalg.norm(out["position"] - d[None, :steps + 1, pos], axis=2)
    return out


# --------------------------------------------------------------------------- driver


def _chunk_job(inputs: SimulationInputs, tracker: Tracker, policies: dict, alpha: float,
               wait: int, seed: int, runs: int, alpha_true, lo: int, hi: int, plant: str,
               parent_pid: int | None = None):
    if parent_pid is not None:  # in a worker: Ctrl-C is the parent's to handle
        from ..workflows.parallel import quiet_worker

        quiet_worker(parent_pid)
    layout = SensorLayout.build(inputs.system, wait)
    draws = draw_runs(seed, runs, range(lo, hi), inputs.A.shape[0], layout.b_max, inputs.steps)
    res = {name: simulate_batch(inputs, tracker, pol, alpha, wait, draws, plant, layout,
                                alpha_true)
           for name, pol in policies.items()}
    return lo, hi, res


def warmup() -> None:
    """Compile (or load from numba's on-disk cache) the closed-loop kernel before workers
    start, with the argument types :func:`simulate_batch` passes (one compiled variant)."""
    a = np.array([[1.0, 0.1], [0.0, 1.0]])
    plant = Plant(a, np.array([[0.0], [0.1]]), 0.1, ("s1", "s2"))
    eye = np.eye(2)
    system = System(a, eye, (Sensor("one", eye, eye, jam="loss"), Sensor("two", eye[:1], eye[:1, :1])))
    inputs = SimulationInputs(plant, system, eye, eye, np.eye(1), reference_states=("s1", "s2"),
                              center=(0.0, 0.0), radius=1.0, period=1.0, duration=0.2)
    draws = draw_runs(0, 1, [0], 2, 2, inputs.steps)
    simulate_batch(inputs, Tracker.build(inputs), (0.5, 0.5), 0.5, 0, draws)
    sample_modes_compiled(inputs, SensorLayout.build(system, 0),
                          as_policy((0.5, 0.5), 2), 0.5, draws)


def policy_bounds(inputs: SimulationInputs, policies: np.ndarray, alpha: float,
                  wait: int) -> np.ndarray:
    """J_est (eq. 22) of each switching matrix of ``policies`` (K, N, N), shape (K,)."""
    policies = np.asarray(policies, dtype=float)
    return np.asarray(bound.j_est_policies(inputs.system, policies, alpha=alpha, wait=wait),
                      dtype=float)


def run_policies(inputs: SimulationInputs, policies: Mapping[str, object],
                 alpha: float, wait: int, runs: int, seed: int, plant: str = "linear",
                 n_jobs: int = 1, progress: Callable[[int], None] | None = None,
                 chunk_runs: int = CHUNK_RUNS,
                 alpha_true: np.ndarray | None = None) -> SimulationResult:
    """Monte Carlo of every policy {name: P (N, N) or (p, q)} on the same ``runs`` runs.

    alpha: stationary jam probability; wait: S2's wait (the paper's D); plant: "linear"
    (eq. 1) or "nonlinear" (eqs. 25-26, the quadrotor only); n_jobs: joblib workers over
    chunks of ``chunk_runs`` runs (results do not depend on it); progress: called in this
    process as progress(k) each time k more runs (all policies) are done, k summing to
    ``runs``.
    Defences (issue 13): a policy may be a mode sampler (see :func:`simulate_batch`; its
    p, q and J_bound are NaN, its extra arrays land in PolicyResult.extra); ``alpha_true``
    (steps,): the true jam rate per step (a time-varying attacker); ``alpha`` is then the
    design alpha, and J_bound is NaN unless alpha_true is constant.
    """
    _check_plant(inputs, plant)
    if runs < 1:
        raise ValueError("runs must be >= 1")
    if not policies:
        raise ValueError("no policies given")
    n_sel = inputs.system.n_selectable
    samplers = {str(k): v for k, v in policies.items() if hasattr(v, "sample")}
    if samplers and n_sel != 2:
        raise ValueError(f"policy {next(iter(samplers))!r}: mode samplers (adaptive) fly a "
                         "chain of two selectable sensors")
    mats = {}
    for name, pol in policies.items():
        if str(name) in samplers:
            continue
        try:
            mats[str(name)] = as_policy(pol, n_sel)
        except ValueError as exc:
            raise ValueError(f"policy {name!r}: {exc}") from None
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    wait = int(wait)
    if wait < 0:
        raise ValueError("wait must be >= 0")
    steps = inputs.steps
    if alpha_true is not None:
        alpha_true = np.asarray(alpha_true, dtype=float)
        if alpha_true.shape != (steps,) or np.any((alpha_true < 0) | (alpha_true > 1)):
            raise ValueError(f"alpha_true must be ({steps},) values in [0, 1]")
    tracker = Tracker.build(inputs)
    layout = SensorLayout.build(inputs.system, wait)
    warmup()  # compile/load once here, so workers only load the on-disk cache
    n_ref = len(inputs.reference_states)
    out = {name: dict(position=np.empty((runs, steps + 1, n_ref)),
                      error=np.empty((runs, steps + 1)),
                      trace_cov=np.empty((runs, steps + 1)),
                      sensor=np.empty((runs, steps), _mode_dtype(layout.n_modes)),
                      attack=np.empty((runs, steps), bool), cost=np.empty(runs))
           for name in list(mats) + list(samplers)}
    bounds = [(lo, min(lo + chunk_runs, runs)) for lo in range(0, runs, chunk_runs)]
    args = (inputs, tracker, {**mats, **samplers}, float(alpha), wait, int(seed), runs,
            alpha_true)
    from ..workflows.parallel import run_in_process

    if run_in_process(n_jobs, len(bounds)):
        results = (_chunk_job(*args, lo, hi, plant) for lo, hi in bounds)
    else:
        from joblib import Parallel, delayed

        # threads unless a backend is configured: the kernel releases the GIL, and
        # threads start in no time (worker processes take seconds to import and load it)
        results = Parallel(n_jobs=n_jobs, return_as="generator_unordered", prefer="threads")(
            delayed(_chunk_job)(*args, lo, hi, plant, os.getpid()) for lo, hi in bounds)
    extra: dict[str, dict] = {name: {} for name in out}
    for lo, hi, res in results:
        for name, arrays in res.items():
            for key, val in arrays.items():
                if key in out[name]:
                    out[name][key][lo:hi] = val
                else:  # a sampler's own arrays
                    extra[name].setdefault(key, np.empty((runs,) + val.shape[1:], val.dtype))
                    extra[name][key][lo:hi] = val
        if progress is not None:
            progress(hi - lo)
    names = [str(k) for k in policies]
    fixed = [k for k in names if k in mats]
    jb = dict.fromkeys(names, math.nan)
    if fixed and (alpha_true is None or np.all(alpha_true == alpha_true[0])):
        alpha_b = float(alpha) if alpha_true is None else float(alpha_true[0])
        jf = policy_bounds(inputs, np.stack([mats[k] for k in fixed]), alpha_b, wait)
        jb.update({k: float(v) for k, v in zip(fixed, jf)})
    pol = {}
    for name in names:
        P = mats.get(name)
        p, q = (float(P[0, 1]), float(P[1, 0])) if P is not None and n_sel == 2 \
            else (math.nan, math.nan)
        pol[name] = PolicyResult(p=p, q=q, J_bound=jb[name], policy=P, extra=extra[name],
                                 **out[name])
    time = np.arange(steps + 1) * inputs.sample_time
    return SimulationResult(time=time,
                            reference=tracker.d[:steps + 1, list(inputs.position_index)].copy(),
                            policies=pol, alpha=float(alpha), wait=wait, plant=plant,
                            seed=int(seed), alpha_true=alpha_true)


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
