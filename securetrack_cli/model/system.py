"""The scenario model: plant, sensors and attacker (paper Sections II, V-A; Remark 2; Section VI).

The paper fixes one plant (the quadrotor), two sensors that read the same states (GPS and
camera) and one attacker (i.i.d. Bernoulli denial of service on the GPS). Remark 2 and
Section VI invite more; this module is the one place that describes a scenario's physics
in those general terms. The config fills it, :mod:`chain` and :mod:`bound` read it.

* :class:`Plant`: x+ = A x + B u + w (eq. 1) with named states.
* :class:`Sensor`: y = C x + v, v ~ N(0, R) (eqs. 2-3); a selectable sensor measures every
  ``wait + 1`` steps while it is in use (the camera's D of eq. 3); an ``always_on`` sensor
  measures at every step and is never chosen by the policy; ``jam`` says what the jammer
  does to it: nothing, removes the measurement (``loss``, eq. 4) or inflates R (``noise``).
* :class:`Attack`: the one jammer behind every jammable sensor; jammed with stationary
  probability alpha, i.i.d. (``bernoulli``, the paper) or as a two-state Markov chain with
  memory ``correlation`` (``bursty``).
* :class:`System`: the estimation side of the Markov jump linear system (A, W, sensors,
  attack): everything the bound of eq. (22) needs.

The selectable sensors, in list order, are S1, S2, ...; for two of them p = P(S1 -> S2) and
q = P(S2 -> S1) as in eq. (5), and S2's wait is the scenario's ``wait`` axis (the paper's D).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

JAM_KINDS = ("none", "loss", "noise")
ATTACK_MODELS = ("bernoulli", "bursty")
#: The plants a simulation flies: the linear model (eq. 1) or, for the quadrotor, the
#: rigid body of eqs. (25)-(26).
PLANTS = ("linear", "nonlinear")
#: The controllers a simulation flies: the hover-linearised LQR of Lemma 4.2 or the
#: time-varying LQR along the quadrotor's flatness nominal (the nonlinear plant only).
CONTROLLERS = ("hover", "trajectory")
#: The estimators: the Kalman filter of eqs. (17)-(19) on the hover model, or the extended
#: Kalman filter through the rigid body's step (the nonlinear plant only).
ESTIMATORS = ("kf", "ekf")


def _frozen(x, ndim: int) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.ndim != ndim:
        raise ValueError(f"expected a {ndim}-d array, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def selection_matrix(measured: tuple[str, ...], states: tuple[str, ...]) -> np.ndarray:
    """C of a sensor that reads the named states (eqs. 2-3): one row per name, in the order
    given, with a 1 in that state's column; shape (len(measured), len(states))."""
    c = np.zeros((len(measured), len(states)))
    for row, name in enumerate(measured):
        c[row, states.index(name)] = 1.0
    return c


@dataclass(frozen=True, eq=False)
class Plant:
    """x(k+1) = A x(k) + B u(k) + w(k) (eq. 1). a (n, n), b (n, l); ``sample_time`` [s];
    ``states`` the n state names; ``quadrotor`` the physical parameters when the plant is
    the paper's quadrotor (needed only by the nonlinear simulation), else None."""

    a: np.ndarray
    b: np.ndarray
    sample_time: float
    states: tuple[str, ...]
    quadrotor: object = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _frozen(self.a, 2))
        object.__setattr__(self, "b", _frozen(self.b, 2))
        n = self.a.shape[0]
        if self.a.shape != (n, n) or self.b.shape[0] != n or len(self.states) != n:
            raise ValueError(f"plant shapes: A {self.a.shape}, B {self.b.shape}, "
                             f"{len(self.states)} state names")

    @property
    def n_states(self) -> int:
        return self.a.shape[0]


@dataclass(frozen=True, eq=False)
class Sensor:
    """One sensor: y = C x + v, v ~ N(0, noise). c (b, n), noise (b, b) > 0."""

    name: str
    c: np.ndarray
    noise: np.ndarray
    jam: str = "none"
    always_on: bool = False
    wait: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "c", _frozen(self.c, 2))
        object.__setattr__(self, "noise", _frozen(self.noise, 2))
        b = self.c.shape[0]
        if self.noise.shape != (b, b):
            raise ValueError(f"sensor {self.name}: noise {self.noise.shape} for {b} rows")
        if self.jam not in JAM_KINDS:
            raise ValueError(f"sensor {self.name}: jam must be one of {JAM_KINDS}")
        if int(self.wait) < 0:
            raise ValueError(f"sensor {self.name}: wait must be >= 0")

    @property
    def rows(self) -> int:
        return self.c.shape[0]


@dataclass(frozen=True)
class Attack:
    """The jammer. ``correlation`` c in [0, 1) (bursty only): P(jammed next | jammed) =
    alpha + c (1 - alpha), P(jammed next | clear) = alpha (1 - c); the stationary jam rate
    is alpha for every c, and c = 0 is Bernoulli. ``inflation`` (> 1) multiplies the
    covariance of a ``jam: noise`` sensor while jammed."""

    model: str = "bernoulli"
    correlation: float = 0.0
    inflation: float = 1.0

    def __post_init__(self) -> None:
        if self.model not in ATTACK_MODELS:
            raise ValueError(f"attack model must be one of {ATTACK_MODELS}")
        if not 0.0 <= self.correlation < 1.0:
            raise ValueError("attack correlation must be in [0, 1)")
        if not self.inflation >= 1.0:
            raise ValueError("attack inflation must be >= 1")

    @property
    def memory(self) -> float:
        """The correlation c that enters the jam chain (0 for Bernoulli)."""
        return float(self.correlation) if self.model == "bursty" else 0.0

    def jam_matrix(self, alpha: float) -> np.ndarray:
        """Transition matrix of the jam state (0 clear, 1 jammed), shape (2, 2)."""
        c = self.memory
        return np.array([[1.0 - alpha * (1.0 - c), alpha * (1.0 - c)],
                         [(1.0 - alpha) * (1.0 - c), alpha + c * (1.0 - alpha)]])


@dataclass(frozen=True, eq=False)
class System:
    """The estimation side of the MJLS (eqs. 1-6): a (n, n), w (n, n) > 0, the sensors (at
    least two selectable ones) and the attacker."""

    a: np.ndarray
    w: np.ndarray
    sensors: tuple[Sensor, ...]
    attack: Attack = field(default_factory=Attack)

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _frozen(self.a, 2))
        object.__setattr__(self, "w", _frozen(self.w, 2))
        object.__setattr__(self, "sensors", tuple(self.sensors))
        n = self.a.shape[0]
        if self.a.shape != (n, n) or self.w.shape != (n, n):
            raise ValueError(f"A {self.a.shape} and W {self.w.shape} must be ({n}, {n})")
        for s in self.sensors:
            if s.c.shape[1] != n:
                raise ValueError(f"sensor {s.name}: C has {s.c.shape[1]} columns, A is {n} x {n}")
        if len(self.selectable) < 2:
            raise ValueError("a scenario needs at least two selectable sensors")

    @classmethod
    def paper(cls, a, w, c, v_gps, v_camera) -> "System":
        """The paper's structure: GPS (jammed, loss) and camera reading the same C."""
        return cls(a, w, (Sensor("gps", c, v_gps, jam="loss"), Sensor("camera", c, v_camera)))

    @property
    def n_states(self) -> int:
        return self.a.shape[0]

    @property
    def selectable(self) -> tuple[int, ...]:
        """Indices (into ``sensors``) of the sensors the policy chooses among: S1, S2, ..."""
        return tuple(i for i, s in enumerate(self.sensors) if not s.always_on)

    @property
    def always_on(self) -> tuple[int, ...]:
        return tuple(i for i, s in enumerate(self.sensors) if s.always_on)

    @property
    def n_selectable(self) -> int:
        return len(self.selectable)

    def waits(self, wait: int) -> tuple[int, ...]:
        """Wait of each selectable sensor: S2's is the ``wait`` axis value (the paper's D),
        the others' their own fixed ``wait``."""
        out = []
        for k, i in enumerate(self.selectable):
            out.append(int(wait) if k == 1 else int(self.sensors[i].wait))
        return tuple(out)

    def paper_matrices(self):
        """(A, W, C, V1, V2) if this is exactly the paper's structure (Bernoulli; S1 a
        loss-jammed sensor without wait; S2 unjammed; both reading the same C; no
        always-on sensor), else None. Such systems use the specialised fast solver."""
        if "_paper" not in self.__dict__:  # asked once per point by searches: kept
            self.__dict__["_paper"] = self._paper_matrices()
        return self.__dict__["_paper"]

    def _paper_matrices(self):
        if self.always_on or self.n_selectable != 2 or self.attack.model != "bernoulli":
            return None
        s1, s2 = (self.sensors[i] for i in self.selectable)
        if s1.jam != "loss" or s2.jam != "none" or int(s1.wait) != 0:
            return None
        if s1.c.shape != s2.c.shape or not np.array_equal(s1.c, s2.c):
            return None
        if not np.all(np.any(s1.c != 0, axis=1)):  # a row reading nothing: not decoupled alike
            return None
        return self.a, self.w, s1.c, s1.noise, s2.noise


class EstimationProblem(System):
    """The paper's two-sensor system from bare matrices (eqs. 1-6): S1 the GPS (jammed with
    ``loss``) and S2 the camera, both reading C; a :class:`System` like any other.

    a (n, n): A; w (n, n): W > 0; c (b, n): C; v_gps (b, b): V1 > 0; v_camera (b, b): V2 > 0.
    """

    def __init__(self, a, w, c, v_gps, v_camera):
        super().__init__(a, w, (Sensor("gps", c, v_gps, jam="loss"), Sensor("camera", c, v_camera)))

    @property
    def c(self) -> np.ndarray:
        return self.sensors[0].c

    @property
    def v_gps(self) -> np.ndarray:
        return self.sensors[0].noise

    @property
    def v_camera(self) -> np.ndarray:
        return self.sensors[1].noise

    @classmethod
    def paper(cls) -> "EstimationProblem":  # type: ignore[override]
        """The paper's scenario: the quadrotor of Section V-A, C = I, W = V1 = I, V2 = 4 I."""
        from .quadrotor import linear_model

        a, _ = linear_model()
        n = a.shape[0]
        return cls(a, np.eye(n), np.eye(n), np.eye(n), 4.0 * np.eye(n))
