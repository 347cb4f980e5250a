"""What one closed-loop Monte Carlo run is made of (paper V-C): the numeric inputs
(:class:`SimulationInputs`), the modes of a system and each mode's measurement
(:class:`SensorLayout`, :class:`Pattern`), the switching matrix (:func:`as_policy`), the
random numbers of each run (:class:`Draws`, :func:`draw_runs`) and the mode paths they
give (:func:`mode_paths`, :func:`mode_paths_compiled`, :func:`scheduled_attack`).

Sensors and modes
-----------------
The selectable sensors S1..SN (:attr:`model.system.System.selectable`) have waits w_i (S2's
is the ``wait`` argument, the paper's D): while S_i is in use it spends phases 0..w_i and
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

Common random numbers
---------------------
Run i uses only ``np.random.default_rng(SeedSequence(seed).spawn(runs)[i])`` and draws,
in this order: z0 (n) standard normal (x0 = X0^{1/2} z0), attack uniforms (steps)
(driving a_k), switch uniforms (steps) (the sensor switches), process noise (steps, n)
standard normal (w = W^{1/2} z), measurement noise (steps, b_max) standard normal, drawn
for every step whether or not it is used. Measurement noise columns: 0..b_sel-1 serve the
active selectable sensor (its first b_i rows; b_sel = the largest b_i), then each
always-on sensor in list order at a fixed offset; a step's noise is R_r^{1/2} applied to
the columns of its rows, so every policy sees the same draws.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import chain
from ..model.quadrotor import QuadrotorParams
from ..model.system import Plant, Sensor, System

#: The quadrotor's circle is tracked on these states by default.
DEFAULT_REFERENCE_STATES = ("x", "y", "z")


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
    #: The mean initial state: "origin" (0), "reference" (the reference's first state)
    #: or n numbers; the filter's x^(0) is this mean.
    initial: "str | tuple[float, ...]" = "origin"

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

    def initial_mean(self, d0: np.ndarray) -> np.ndarray | None:
        """The mean initial state (n,) given the reference's first state ``d0`` (n,);
        None for the origin (the runs start from X0^{1/2} z0 alone)."""
        if isinstance(self.initial, str):
            return None if self.initial == "origin" else np.array(d0, dtype=float)
        mean = np.array(self.initial, dtype=float)
        if mean.shape != (self.plant.n_states,):
            raise ValueError(f"initial has {mean.size} numbers, expected {self.plant.n_states}")
        return mean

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
        ``scenario.system()``), X0 (``scenario.initial``) and ``scenario.simulation``
        (center, radius, period, duration, Q, R, states)."""
        sim = scenario.simulation
        plant = scenario.plant()
        system = scenario.system()
        if callable(getattr(scenario, "reference_states", None)):   # indices; a UserError
            states = tuple(plant.states[i] for i in scenario.reference_states())  # if missing
        else:
            states = tuple(getattr(sim, "states", None) or DEFAULT_REFERENCE_STATES)
        return cls(plant, system, np.array(scenario.initial, dtype=float), np.asarray(sim.Q),
                   np.asarray(sim.R),
                   reference_states=states, center=tuple(sim.center), radius=float(sim.radius),
                   period=float(sim.period), duration=float(sim.duration),
                   initial=getattr(sim, "initial", "origin"))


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
            r = block_diagonal([p[1] for p in parts])
            cols = np.concatenate([p[2] for p in parts])
            full = cols.size == b_max and np.array_equal(cols, np.arange(b_max))
            return Pattern(c, r, square_root_factor(r), None if full else cols)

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


def block_diagonal(blocks) -> np.ndarray:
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


def square_root_factor(m: np.ndarray) -> np.ndarray:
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


# --------------------------------------------------------------------------- mode paths


def mode_paths(inputs: SimulationInputs, layout: SensorLayout, policy: np.ndarray,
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
    alpha_true[k], from the same uniforms as :func:`chain.sample_jam`: Bernoulli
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


def mode_paths_compiled(inputs: SimulationInputs, layout: SensorLayout, policy: np.ndarray,
                        alpha: float, draws: Draws) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mode_paths` in the compiled kernel (:func:`kernel.sample_paths`): the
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


def mode_dtype(n_modes: int):
    return np.int8 if n_modes < 127 else np.int16

