"""The resolved scenario: frozen config dataclasses, their numerical views and hashes.

A :class:`Scenario` is what a scenario file resolves to (:mod:`load` reads and validates
the file, :mod:`sections` fills in the defaults). Every key is optional except ``name``;
the defaults are the paper's scenario (Section V, Fig. 2). Whatever keys the file used,
a Scenario holds one representation: a plant (the quadrotor's parameters, key ``model``,
or the matrices of key ``plant``), a tuple of sensors, one attacker, the process noise.
The paper's keys are read into it: gps and camera are two sensors reading the states of
``measured`` (one C) with the noises ``noise.gps`` and ``noise.camera``, the gps lost while
jammed (eq. 4), and the attacker is Bernoulli. :meth:`Scenario.plant` and
:meth:`Scenario.system` give the model's objects (:mod:`~securetrack_cli.model.system`).

:meth:`Scenario.to_dict` is the full resolved config in the file's own keys (written into
every result file as YAML; ``written`` records which keys the file described its sensors
and attacker with); :meth:`Scenario.physics_dict` is the part that determines the bound,
and its SHA-256 keys the sweep cache.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import yaml

from ..errors import UserError
from ..model import linalg as _linalg
from ..model import quadrotor as _quadrotor
from ..model.naming import PAPER_NAMES, Names, names_of
from ..model.quadrotor import N_INPUTS, N_STATES, STATE_NAMES, STATE_UNITS, QuadrotorParams
from ..model.system import Attack, Plant, Sensor, System, selection_matrix
from .integrity import DetectorConfig, SpoofConfig, integrity_dict
from .reader import Matrix
from .study import StudyParameter

#: The quadrotor's circle is tracked on these states unless simulation.reference.states.
QUADROTOR_REFERENCE_STATES = ("x", "y", "z")
#: The paper's two sensors (key ``measured``): name and what the jammer does to each.
PAPER_SENSORS = (("gps", "loss"), ("camera", "none"))


def identity(n: int, scale: float = 1.0) -> Matrix:
    """scale I (n x n) as a config holds a matrix."""
    return tuple(tuple(scale if i == j else 0.0 for j in range(n)) for i in range(n))


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class ModelConfig:
    """Key ``model``: the quadrotor's physical parameters (paper Section V-A); its plant is
    the hover linearisation, discretised by a zero-order hold (eq. 1)."""

    mass: float = 0.468
    gravity: float = 9.81
    drag: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inertia: tuple[float, float, float] = (4.85e-3, 4.85e-3, 8.801e-3)
    sample_time: float = 0.1

    #: The file's key, the state names and units, the default reference states.
    key = "model"
    states = STATE_NAMES
    units = STATE_UNITS
    reference_states = QUADROTOR_REFERENCE_STATES

    def params(self) -> QuadrotorParams:
        return QuadrotorParams(mass=self.mass, gravity=self.gravity, drag=tuple(self.drag),
                               inertia=tuple(self.inertia), sample_time=self.sample_time)

    def quadrotor(self) -> QuadrotorParams:
        """The rigid body's parameters (the nonlinear simulation flies them)."""
        return self.params()

    def discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (12, 12), B (12, 4)) of eq. (1)."""
        return _quadrotor.linear_model(self.params())

    def to_dict(self) -> dict[str, Any]:
        return {"mass": float(self.mass), "gravity": float(self.gravity),
                "drag": [float(x) for x in self.drag],
                "inertia": [float(x) for x in self.inertia],
                "sample_time": float(self.sample_time)}


@dataclass(frozen=True)
class PlantConfig:
    """Key ``plant``: a linear plant given by its matrices, x+ = A x + B u + w, or
    dx/dt = A x + B u with ``time: continuous`` (zero-order hold with ``sample_time``)."""

    a: Matrix
    b: Matrix
    time: str = "discrete"
    sample_time: float = 1.0
    states: tuple[str, ...] = ()
    units: tuple[str, ...] = ()

    #: The file's key; no default reference states (simulate needs them given).
    key = "plant"
    reference_states = ()

    def quadrotor(self) -> None:
        """None: not the quadrotor (no rigid body to fly)."""
        return None

    def discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (n, n), B (n, m)) of the discrete-time model (eq. 1)."""
        a, b = np.array(self.a, dtype=float), np.array(self.b, dtype=float)
        if self.time == "continuous":
            return _linalg.zoh(a, b, self.sample_time)
        return a, b

    def to_dict(self) -> dict[str, Any]:
        out = {"A": _plain_matrix(self.a), "B": _plain_matrix(self.b), "time": str(self.time),
               "sample_time": float(self.sample_time), "states": [str(x) for x in self.states]}
        if self.units:  # only when given: a plant without units keeps its config hash
            out["units"] = [str(u) for u in self.units]
        return out


@dataclass(frozen=True)
class SensorConfig:
    """One sensor: the state names it measures (its C selects them), its noise covariance,
    what the jammer does to it, always_on, its fixed wait (an entry of ``sensors``, or gps
    and camera from ``measured``, ``noise.gps``, ``noise.camera``)."""

    name: str
    measured: tuple[str, ...]
    noise: Matrix
    jam: str = "none"
    always_on: bool = False
    wait: int = 0


def paper_sensors(measured: tuple[str, ...], gps: Matrix,
                  camera: Matrix) -> tuple[SensorConfig, SensorConfig]:
    """The paper's gps (lost while jammed, eq. 4) and camera, both reading ``measured``."""
    (s1, jam1), (s2, jam2) = PAPER_SENSORS
    return (SensorConfig(s1, tuple(measured), gps, jam=jam1),
            SensorConfig(s2, tuple(measured), camera, jam=jam2))


@dataclass(frozen=True)
class AttackConfig:
    """Key ``attack``. ``correlation`` / ``inflation`` are None when not given."""

    model: str = "bernoulli"
    correlation: float | None = None
    inflation: float | None = None

    def resolved(self) -> Attack:
        return Attack(model=self.model, correlation=self.correlation or 0.0,
                      inflation=self.inflation if self.inflation is not None else 1.0)


@dataclass(frozen=True)
class SimulationConfig:
    """Closed-loop Monte Carlo settings: circular reference, LQR weights, runs."""

    center: tuple[float, float, float] = (0.0, 0.0, 30.0)
    radius: float = 30.0
    period: float = 60.0
    duration: float = 60.0
    state_weight: Matrix = identity(N_STATES)
    input_weight: Matrix = identity(N_INPUTS)
    runs: int = 100
    seed: int = 2017
    plant: str = "linear"
    controller: str = "hover"  # hover (Lemma 4.2) | trajectory (TV-LQR, nonlinear plant)
    estimator: str = "kf"  # kf (eqs. 17-19) | ekf (nonlinear plant)
    states: tuple[str, ...] = QUADROTOR_REFERENCE_STATES
    alpha: float = 0.2  # attack probability simulated (the paper's Fig. 3a)
    wait: int = 0  # camera wait D simulated
    #: Defences: piecewise-constant true alpha ((from_seconds, alpha), ...), empty:
    #: the true alpha is --alpha; the adaptive policy's window and probe; the robust interval.
    attack_schedule: tuple[tuple[float, float], ...] = ()
    adaptive_window: int = 50
    adaptive_probe: float = 0.05
    robust: tuple[float, float] | None = None
    #: The mean initial state: "origin", "reference" or n numbers (simulation.initial).
    initial: "str | tuple[float, ...]" = "origin"
    #: Integrity attacks (:mod:`integrity`): the spoofer and the residual detector, None
    #: when absent (then simulate is the jammer's alone).
    spoof: SpoofConfig | None = None
    detector: DetectorConfig | None = None

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 (the paper's name)
        return np.array(self.state_weight, dtype=float)

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        return np.array(self.input_weight, dtype=float)


#: The keys whose presence ``Scenario.written`` records: with ``sensors`` the file listed
#: its sensors (without, gps and camera came from measured, noise.gps, noise.camera); with
#: ``attack`` it had that key (without, the attacker is the default and none is written).
WRITTEN_KEYS = ("sensors", "attack")


@dataclass(frozen=True)
class Scenario:
    """A fully resolved, validated scenario. Build it with :func:`load.parse_config`,
    :func:`load.load_config` or :func:`load.default_scenario`; :func:`load.with_options`
    applies simulate's options, :func:`load.with_updates` re-validates other changes.

    ``plant_config``: the quadrotor's parameters (key ``model``) or the plant's matrices
    (key ``plant``); ``sensors``: every sensor in file order (S1, S2, ... the selectable
    ones); ``attack``: the jammer (Bernoulli unless the file says otherwise); ``process``:
    W; ``initial``: X0. ``written``: which of :data:`WRITTEN_KEYS` the file used (without
    ``sensors`` the sensors are the paper's gps and camera of ``measured``), kept so that
    :meth:`to_dict` writes back the file's own keys. ``study``: the parameters of the
    ``study`` section (:mod:`.study`), none for a plain scenario."""

    name: str
    plant_config: ModelConfig | PlantConfig
    sensors: tuple[SensorConfig, ...]
    process: Matrix
    initial: Matrix
    wait: tuple[int, ...]
    alpha: tuple[float, ...]
    p: tuple[float, ...]
    q: tuple[float, ...]
    tol: float = 1e-9
    max_iter: int = 100_000
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    attack: AttackConfig = field(default_factory=AttackConfig)
    written: frozenset[str] = frozenset()
    study: tuple[StudyParameter, ...] = ()

    def __post_init__(self) -> None:
        if not set(self.written) <= set(WRITTEN_KEYS):
            raise ValueError(f"written: {sorted(self.written)} not among {WRITTEN_KEYS}")
        if "sensors" not in self.written and (
                len(self.sensors) != 2 or self.sensors != paper_sensors(
                    self.sensors[0].measured, self.sensors[0].noise, self.sensors[1].noise)):
            raise ValueError("without `sensors` written, the sensors are the paper's gps "
                             "and camera reading one `measured`")
        if "attack" not in self.written and self.attack != AttackConfig():
            raise ValueError("without `attack` written, the attacker is the default one")

    @property
    def is_quadrotor(self) -> bool:
        """The plant is the paper's quadrotor (key ``model``): its rigid body can be flown."""
        return isinstance(self.plant_config, ModelConfig)

    # ---- numerical views
    def plant(self) -> Plant:
        """The plant of eq. (1): the quadrotor of ``model`` or the ``plant`` matrices."""
        pc = self.plant_config
        a, b = _discretised(pc)
        return Plant(a, b, pc.sample_time, tuple(pc.states), quadrotor=pc.quadrotor())

    def sensor_list(self) -> tuple[Sensor, ...]:
        """The sensors of eqs. (2-3), in file order."""
        states = tuple(self.plant_config.states)
        return tuple(Sensor(s.name, selection_matrix(s.measured, states),
                            np.array(s.noise, dtype=float), jam=s.jam,
                            always_on=s.always_on, wait=s.wait)
                     for s in self.sensors)

    def system(self) -> System:
        """The estimation side of the MJLS (A, W, sensors, attacker). Built once per
        Scenario (it is immutable): callers along one command share it, and with it the
        bound's per-System caches (decoupling)."""
        cached = self.__dict__.get("_system")
        if cached is not None:
            return cached
        system = System(self.plant().a, np.array(self.process, dtype=float),
                        self.sensor_list(), self.attack.resolved())
        object.__setattr__(self, "_system", system)  # not a field: eq, hash, repr unchanged
        return system

    def names(self) -> Names:
        """The words of this scenario's tables and figures (:mod:`~securetrack_cli.model.
        naming`): the paper's for the quadrotor with a gps and a camera, else the sensors',
        reference states' and units' own names."""
        system = self.system()
        sensors = tuple(system.sensors[i].name for i in system.selectable)
        states = tuple(self.simulation.states)
        pc = self.plant_config
        if self.is_quadrotor and sensors == tuple(n for n, _ in PAPER_SENSORS) \
                and states == pc.reference_states:
            return PAPER_NAMES
        units = dict(zip(pc.states, pc.units))
        return names_of(sensors, states, tuple(units.get(x, "") for x in states),
                        tuple(pc.units), quadrotor=self.is_quadrotor)

    def reference_states(self) -> tuple[int, ...]:
        """Indices of the 2 or 3 states that track the circle (simulation.reference.states);
        a UserError naming the key for a ``plant`` that does not give them (simulate needs
        them; a sweep does not, so a scalar plant can be swept)."""
        states = self.simulation.states
        if not states:
            raise UserError(f"scenario {self.name}: simulation.reference.states: required to "
                            "simulate a `plant` (2 or 3 state names that track the circle)")
        names = tuple(self.plant_config.states)
        return tuple(names.index(x) for x in states)

    def matrices(self) -> dict[str, np.ndarray]:
        """A, B (eq. 1), W, X0 and, for the paper's structure (gps and camera reading one
        C, Bernoulli jamming), C (eqs. 2-3), V1, V2, as fresh float arrays."""
        plant = self.plant()
        out = {"A": np.array(plant.a), "B": np.array(plant.b),
               "W": np.array(self.process, dtype=float),
               "X0": np.array(self.initial, dtype=float)}
        paper = self.system().paper_matrices()
        if paper is not None:
            out.update(C=np.array(paper[2]), V1=np.array(paper[3]), V2=np.array(paper[4]))
        return out

    # ---- serialisation
    def to_dict(self) -> dict[str, Any]:
        """The full resolved config in the YAML schema and the file's own keys, plain
        Python types only: ``model`` or ``plant``; ``sensors`` if the file listed them,
        else ``measured`` and the gps and camera noise; ``attack`` only when given."""
        pc, sc = self.plant_config, self.simulation
        out: dict[str, Any] = {"name": str(self.name), pc.key: pc.to_dict()}
        noise = {"process": _plain_matrix(self.process)}
        if "sensors" in self.written:
            out["sensors"] = _sensors_dict(self.sensors)
        else:
            gps, camera = self.sensors
            out["measured"] = [str(s) for s in gps.measured]
            noise.update(gps=_plain_matrix(gps.noise), camera=_plain_matrix(camera.noise))
        if "attack" in self.written:
            out["attack"] = _attack_dict(self.attack)
        noise["initial"] = _plain_matrix(self.initial)
        reference: dict[str, Any] = {"center": [float(x) for x in sc.center],
                                     "radius": float(sc.radius), "period": float(sc.period)}
        if sc.states and tuple(sc.states) != pc.reference_states:
            reference["states"] = [str(x) for x in sc.states]
        out.update({
            "noise": noise,
            "wait": [int(d) for d in self.wait],
            "alpha": [float(x) for x in self.alpha],
            "grid": {"p": [float(x) for x in self.p], "q": [float(x) for x in self.q]},
            "solver": {"tol": float(self.tol), "max_iter": int(self.max_iter)},
            "simulation": {
                "reference": reference,
                "duration": float(sc.duration),
                "weights": {"state": _plain_matrix(sc.state_weight),
                            "input": _plain_matrix(sc.input_weight)},
                "runs": int(sc.runs),
                "seed": int(sc.seed),
                "plant": str(sc.plant),
                "alpha": float(sc.alpha),
                "wait": int(sc.wait),
                **_initial_dict(sc),
                **_defences_dict(sc),
                **integrity_dict(sc.spoof, sc.detector),
            },
        })
        if self.study:
            out["study"] = {p.path: p.to_dict() for p in self.study}
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def physics_dict(self) -> dict[str, Any]:
        """What determines the bound apart from D, alpha, the grid and the solver: the
        resolved plant (discrete A, B), every sensor (its C rows, noise, jam, always_on,
        wait), the attacker, W and, for the quadrotor, the model, so changing any misses
        the cache. A file in the paper's keys alone (the quadrotor, ``measured``, neither
        ``sensors`` nor ``attack``) keeps the form its hash has always had: the model, the
        measured states and W, V1, V2."""
        pc = self.plant_config
        if self.is_quadrotor and not self.written:
            gps, camera = self.sensors
            return {"model": pc.to_dict(), "measured": [str(s) for s in gps.measured],
                    "noise": {"process": _plain_matrix(self.process),
                              "gps": _plain_matrix(gps.noise),
                              "camera": _plain_matrix(camera.noise)}}
        plant = self.plant()
        attack = self.attack.resolved()
        out: dict[str, Any] = {
            "plant": {"A": _plain_matrix(plant.a), "B": _plain_matrix(plant.b),
                      "sample_time": float(plant.sample_time),
                      "states": [str(x) for x in plant.states]},
            "sensors": [{"name": s.name, "C": _plain_matrix(s.c), "noise": _plain_matrix(s.noise),
                         "jam": s.jam, "always_on": bool(s.always_on), "wait": int(s.wait)}
                        for s in self.system().sensors],
            "attack": {"model": attack.model, "correlation": float(attack.correlation),
                       "inflation": float(attack.inflation)},
            "noise": {"process": _plain_matrix(self.process)},
        }
        if self.is_quadrotor:
            out["model"] = pc.to_dict()
        return out

    def physics_sha256(self) -> str:
        return _sha256(self.physics_dict())

    def config_sha256(self) -> str:
        return _sha256(self.to_dict())


# ------------------------------------------------------------------ serialisation helpers


def _initial_dict(sc: SimulationConfig) -> dict[str, Any]:
    """simulation.initial where it is not the default (origin): a config without it keeps
    its dictionary and hash."""
    if sc.initial == "origin":
        return {}
    return {"initial": sc.initial if isinstance(sc.initial, str)
            else [float(x) for x in sc.initial]}


def _defences_dict(sc: SimulationConfig) -> dict[str, Any]:
    """The controller, estimator and defence keys of ``simulation``, only where they are
    set or differ from the defaults: a config without them has none of these keys in its
    dictionary (nor hash)."""
    out: dict[str, Any] = {}
    if sc.controller != "hover":
        out["controller"] = str(sc.controller)
    if sc.estimator != "kf":
        out["estimator"] = str(sc.estimator)
    if sc.attack_schedule:
        out["attack_schedule"] = [{"from": float(t), "alpha": float(a)}
                                  for t, a in sc.attack_schedule]
    d = SimulationConfig()
    if (sc.adaptive_window, sc.adaptive_probe) != (d.adaptive_window, d.adaptive_probe):
        out["adaptive"] = {"window": int(sc.adaptive_window), "probe": float(sc.adaptive_probe)}
    if sc.robust is not None:
        out["robust"] = [float(sc.robust[0]), float(sc.robust[1])]
    return out


def _sensors_dict(sensors: tuple[SensorConfig, ...]) -> list[dict[str, Any]]:
    """The sensors as in the file; ``wait`` only where it applies (not on S2, whose wait
    is the ``wait`` axis, nor on an always_on sensor)."""
    selectable = [i for i, s in enumerate(sensors) if not s.always_on]
    out = []
    for i, sc in enumerate(sensors):
        d = {"name": str(sc.name), "measured": [str(x) for x in sc.measured],
             "noise": _plain_matrix(sc.noise), "jam": str(sc.jam),
             "always_on": bool(sc.always_on)}
        if not sc.always_on and selectable.index(i) != 1:
            d["wait"] = int(sc.wait)
        out.append(d)
    return out


def _attack_dict(ac: AttackConfig) -> dict[str, Any]:
    out: dict[str, Any] = {"model": str(ac.model)}
    if ac.correlation is not None:
        out["correlation"] = float(ac.correlation)
    if ac.inflation is not None:
        out["inflation"] = float(ac.inflation)
    return out


def _plain_matrix(m: Any) -> list[list[float]]:
    return [[float(x) for x in row] for row in m]


def _sha256(obj: Any) -> str:
    # json writes floats with float.__repr__ (shortest round-trip form); -0.0 never
    # occurs (parsing normalises it to 0.0), NaN/inf are impossible after validation.
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------------- numerical helpers


@lru_cache(maxsize=64)
def _discretised(source: ModelConfig | PlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (1), read-only (cached: the matrix exponential once per physics)."""
    a, b = source.discrete()
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b

