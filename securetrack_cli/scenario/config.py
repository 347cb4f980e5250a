"""Scenario files: YAML -> a frozen, validated :class:`Scenario`.

The YAML is read with ``yaml.safe_load`` only (tags that would construct Python objects
are refused, never executed). Every problem with the input raises
:class:`~securetrack_cli.errors.UserError` with one line naming the file, the key path
and what is wrong, e.g.::

    config.yaml: noise.gps: must be symmetric positive definite (min eigenvalue -0.5)

Every key is optional except ``name``; the defaults are the paper's scenario (Section V,
Fig. 2). The keys ``plant``, ``sensors`` and ``attack`` go beyond it (issue 11); a config
without them resolves exactly as before they existed (same ``to_dict``, same
``physics_sha256``, hence the same sweep cache entries). :meth:`Scenario.plant` and
:meth:`Scenario.system` give the core's :mod:`scenario` objects.

Which keys a mapping may have, which are required, the allowed values of enumerations and
the mutually exclusive keys come from the table :data:`keys.SPEC`, which also generates the
JSON Schema (``securetrack schema``). The numerical core never imports this module; this
module imports the core. See ``docs/config-keys.md`` for the table of keys.
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import numbers
import os
import re
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import yaml

from . import keys as _keys
from ..model import linalg as _linalg
from ..model import quadrotor as _model
from ..model import system as _scenario
from ..errors import UserError
from .keys import MAX_WAIT, PLANTS, TIMES  # noqa: F401 (config.PLANTS, config.TIMES: public names)
from ..model.quadrotor import N_INPUTS, N_STATES, STATE_NAMES, QuadrotorParams

Matrix = tuple[tuple[float, ...], ...]

#: Refuse sweeps whose result array (n_D * n_alpha * n_p * n_q float64) exceeds this.
MAX_GRID_BYTES = 4 * 2**30
#: Most values one alpha/p/q axis may have (a range is refused before it is built).
MAX_AXIS_VALUES = 1_000_000
#: Most selectable sensors (not always_on) a scenario may have: S1, S2, ... (Remark 2;
#: `sweep` takes exactly two, `optimize` any number up to this).
MAX_SELECTABLE = 4
#: Fewest selectable sensors (p and q need two).
MIN_SELECTABLE = 2
#: Largest number of states of a `plant` (the bound works with n x n matrices per mode).
MAX_PLANT_STATES = 200
#: Largest integer accepted for runs, seed, max_iter (numpy int64).
MAX_INT = 2**63 - 1
#: Config files larger than this are refused unread.
MAX_FILE_BYTES = 10 * 2**20
#: Relative asymmetry tolerated in a covariance/weight matrix (it is then symmetrised).
SYMMETRY_RTOL = 1e-12
#: A positive definite matrix must have lambda_min > PD_RCOND * lambda_max.
PD_RCOND = 1e-12
#: The quadrotor's circle is tracked on these states unless simulation.reference.states.
QUADROTOR_REFERENCE_STATES = ("x", "y", "z")


def _eye(n: int, scale: float = 1.0) -> Matrix:
    return tuple(tuple(scale if i == j else 0.0 for j in range(n)) for i in range(n))


def _paper_range() -> tuple[float, ...]:
    return tuple(round(k * 0.01, 12) for k in range(101))


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class ModelConfig:
    """Physical parameters of the quadrotor (paper Section V-A)."""

    mass: float = 0.468
    gravity: float = 9.81
    drag: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inertia: tuple[float, float, float] = (4.85e-3, 4.85e-3, 8.801e-3)
    sample_time: float = 0.1

    def params(self) -> QuadrotorParams:
        return QuadrotorParams(mass=self.mass, gravity=self.gravity, drag=tuple(self.drag),
                               inertia=tuple(self.inertia), sample_time=self.sample_time)


@dataclass(frozen=True)
class PlantConfig:
    """A linear plant given by its matrices (key ``plant``): x+ = A x + B u + w, or
    dx/dt = A x + B u with ``time: continuous`` (zero-order hold with ``sample_time``)."""

    a: Matrix
    b: Matrix
    time: str = "discrete"
    sample_time: float = 1.0
    states: tuple[str, ...] = ()

    def discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (n, n), B (n, m)) of the discrete-time model (eq. 1)."""
        a, b = np.array(self.a, dtype=float), np.array(self.b, dtype=float)
        if self.time == "continuous":
            return _linalg.zoh(a, b, self.sample_time)
        return a, b


@dataclass(frozen=True)
class SensorConfig:
    """One entry of ``sensors``: the state names it measures (its C selects them), its
    noise covariance, what the jammer does to it, always_on, its fixed wait."""

    name: str
    measured: tuple[str, ...]
    noise: Matrix
    jam: str = "none"
    always_on: bool = False
    wait: int = 0


@dataclass(frozen=True)
class AttackConfig:
    """Key ``attack``. ``correlation`` / ``inflation`` are None when not given."""

    model: str = "bernoulli"
    correlation: float | None = None
    inflation: float | None = None

    def resolved(self) -> _scenario.Attack:
        return _scenario.Attack(model=self.model, correlation=self.correlation or 0.0,
                                inflation=self.inflation if self.inflation is not None else 1.0)


@dataclass(frozen=True)
class SimulationConfig:
    """Closed-loop Monte Carlo settings: circular reference, LQR weights, runs."""

    center: tuple[float, float, float] = (0.0, 0.0, 30.0)
    radius: float = 30.0
    period: float = 60.0
    duration: float = 60.0
    state_weight: Matrix = _eye(N_STATES)
    input_weight: Matrix = _eye(N_INPUTS)
    runs: int = 100
    seed: int = 2017
    plant: str = "linear"
    states: tuple[str, ...] = QUADROTOR_REFERENCE_STATES
    alpha: float = 0.2  # attack probability simulated (the paper's Fig. 3a)
    wait: int = 0  # camera wait D simulated
    #: Defences (issue 13): piecewise-constant true alpha ((from_seconds, alpha), ...), empty:
    #: the true alpha is --alpha; the adaptive policy's window and probe; the robust interval.
    attack_schedule: tuple[tuple[float, float], ...] = ()
    adaptive_window: int = 50
    adaptive_probe: float = 0.05
    robust: tuple[float, float] | None = None

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 (the paper's name)
        return np.array(self.state_weight, dtype=float)

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        return np.array(self.input_weight, dtype=float)


@dataclass(frozen=True)
class Scenario:
    """A fully resolved, validated scenario. Build it with :func:`parse_config`,
    :func:`load_config` or :func:`default_scenario`; :meth:`with_updates` re-validates."""

    name: str
    model: ModelConfig
    measured: tuple[str, ...]
    process: Matrix
    gps: Matrix
    camera: Matrix
    initial: Matrix
    wait: tuple[int, ...]
    alpha: tuple[float, ...]
    p: tuple[float, ...]
    q: tuple[float, ...]
    tol: float = 1e-9
    max_iter: int = 100_000
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    #: The new scenario keys (issue 11); None when absent. With ``plant_config`` the
    #: ``model`` field is unused; with ``sensors`` ``measured``, ``gps``, ``camera`` are empty.
    plant_config: PlantConfig | None = None
    sensors: tuple[SensorConfig, ...] | None = None
    attack: AttackConfig | None = None

    @property
    def is_quadrotor(self) -> bool:
        return self.plant_config is None

    @property
    def is_general(self) -> bool:
        """True if any of the keys plant, sensors, attack is given."""
        return not (self.plant_config is None and self.sensors is None and self.attack is None)

    # ---- numerical views
    def plant(self) -> _scenario.Plant:
        """The plant of eq. (1): the quadrotor of ``model`` or the ``plant`` matrices."""
        if self.plant_config is None:
            params = self.model.params()
            a, b = _discretised(self.model)
            return _scenario.Plant(a, b, params.sample_time, STATE_NAMES, quadrotor=params)
        pc = self.plant_config
        a, b = _discretised(pc)
        return _scenario.Plant(a, b, pc.sample_time, pc.states)

    def sensor_list(self) -> tuple[_scenario.Sensor, ...]:
        """The sensors, in file order (gps, camera for a config without ``sensors``)."""
        if self.sensors is None:
            c = _selection(self.measured, self.plant().states)
            return (_scenario.Sensor("gps", c, np.array(self.gps, dtype=float), jam="loss"),
                    _scenario.Sensor("camera", c, np.array(self.camera, dtype=float)))
        states = self.plant().states
        return tuple(_scenario.Sensor(s.name, _selection(s.measured, states),
                                      np.array(s.noise, dtype=float), jam=s.jam,
                                      always_on=s.always_on, wait=s.wait)
                     for s in self.sensors)

    def system(self) -> _scenario.System:
        """The estimation side of the MJLS (A, W, sensors, attacker). Without the new keys
        this is ``System.paper(A, W, C, V1, V2)`` of :meth:`problem`. Built once per
        Scenario (it is immutable): callers along one command share it, and with it the
        bound's per-System caches (decoupling)."""
        cached = self.__dict__.get("_system")
        if cached is not None:
            return cached
        w = np.array(self.process, dtype=float)
        if not self.is_general:
            m = self.matrices()
            system = _scenario.System.paper(m["A"], m["W"], m["C"], m["V1"], m["V2"])
        else:
            attack = (self.attack or AttackConfig()).resolved()
            system = _scenario.System(self.plant().a, w, self.sensor_list(), attack)
        object.__setattr__(self, "_system", system)  # not a field: eq, hash, repr unchanged
        return system

    def reference_states(self) -> tuple[int, ...]:
        """Indices of the 2 or 3 states that track the circle (simulation.reference.states);
        a UserError naming the key for a ``plant`` that does not give them (simulate needs
        them; a sweep does not, so a scalar plant can be swept)."""
        states = self.simulation.states
        if not states:
            raise UserError(f"scenario {self.name}: simulation.reference.states: required to "
                            "simulate a `plant` (2 or 3 state names that track the circle)")
        names = self.plant().states
        return tuple(names.index(x) for x in states)

    def matrices(self) -> dict[str, np.ndarray]:
        """A, B (eq. 1), W, X0 and, for the paper's structure (gps and camera reading one
        C, Bernoulli jamming), C (eqs. 2-3), V1, V2, as fresh float arrays."""
        if not self.is_general:
            a, b = _model.linear_model(self.model.params())
            return {
                "A": a, "B": b, "C": _model.output_matrix(list(self.measured)),
                "W": np.array(self.process, dtype=float),
                "V1": np.array(self.gps, dtype=float),
                "V2": np.array(self.camera, dtype=float),
                "X0": np.array(self.initial, dtype=float),
            }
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
        """The full resolved config in the YAML schema, plain Python types only. A config
        without the new keys gives exactly the dictionary it gave before they existed."""
        mc, sc = self.model, self.simulation
        out: dict[str, Any] = {"name": str(self.name)}
        if self.plant_config is None:
            out["model"] = _model_dict(mc)
        else:
            out["plant"] = _plant_dict(self.plant_config)
        if self.sensors is None:
            out["measured"] = [str(s) for s in self.measured]
        else:
            out["sensors"] = _sensors_dict(self.sensors)
        if self.attack is not None:
            out["attack"] = _attack_dict(self.attack)
        noise = {"process": _plain_matrix(self.process)}
        if self.sensors is None:
            noise.update(gps=_plain_matrix(self.gps), camera=_plain_matrix(self.camera))
        noise["initial"] = _plain_matrix(self.initial)
        reference: dict[str, Any] = {"center": [float(x) for x in sc.center],
                                     "radius": float(sc.radius), "period": float(sc.period)}
        if sc.states and (not self.is_quadrotor or tuple(sc.states) != QUADROTOR_REFERENCE_STATES):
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
                **_defences_dict(sc),
            },
        })
        return out

    def describe(self) -> list[str]:
        """Lines summarising the resolved plant, sensors and attacker (for ``validate``)."""
        plant = self.plant()
        kind = ("the quadrotor (model)" if self.is_quadrotor
                else f"linear ({self.plant_config.time} time)")
        lines = [f"plant: {kind}, {_count(plant.n_states, 'state')}, "
                 f"{_count(plant.b.shape[1], 'input')}, sample time {_fmt(plant.sample_time)} s"]
        system = self.system()
        waits = ", ".join(str(d) for d in self.wait)
        order = {i: f"S{k + 1}" for k, i in enumerate(system.selectable)}
        lines.append(f"sensors ({len(system.sensors)}):")
        for i, sen in enumerate(system.sensors):
            names = [plant.states[j] for j in np.argmax(sen.c, axis=1)]
            role = order.get(i, "always on")
            if role == "S2":
                wait = f"wait: the wait axis D = {waits}"
            elif role == "always on":
                wait = "every step"
            else:
                wait = f"wait {int(sen.wait)}"
            lines.append(f"  {sen.name} [{role}]: measures {', '.join(names)} "
                         f"({_count(sen.rows, 'row')});"
                         f" noise {_matrix_summary(sen.noise)}; jam {sen.jam}; {wait}")
        attack = system.attack
        text = f"attack: {attack.model}"
        if attack.model == "bursty":
            c = attack.memory
            text += (f", correlation c = {_fmt(c)} (P(jammed next | jammed) = alpha + {_fmt(c)}"
                     f" (1 - alpha), mean burst at alpha = 0.5: "
                     f"{_fmt(1.0 / (1.0 - (0.5 + 0.5 * c)))} steps)")
        else:
            text += " (jammed i.i.d. with probability alpha)"
        if any(sen.jam == "noise" for sen in system.sensors):
            text += f", inflation {_fmt(attack.inflation)}"
        jammed = [sen.name for sen in system.sensors if sen.jam != "none"]
        text += f"; jams {', '.join(jammed) if jammed else 'no sensor'}"
        lines.append(text)
        states = self.simulation.states
        lines.append(f"simulate: the circle on {', '.join(states)}" if states else
                     "simulate: needs simulation.reference.states (2 or 3 state names)")
        return lines

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def physics_dict(self) -> dict[str, Any]:
        """What determines the bound apart from D, alpha, the grid and the solver. With the
        new keys it also holds the resolved plant (discrete A, B), every sensor (its C
        rows, noise, jam, always_on, wait) and the attacker, so changing any misses the
        cache; without them it is exactly what it was before they existed."""
        if not self.is_general:
            return {
                "model": _model_dict(self.model),
                "measured": [str(s) for s in self.measured],
                "noise": {"process": _plain_matrix(self.process),
                          "gps": _plain_matrix(self.gps),
                          "camera": _plain_matrix(self.camera)},
            }
        plant = self.plant()
        attack = (self.attack or AttackConfig()).resolved()
        out: dict[str, Any] = {
            "plant": {"A": _plain_matrix(plant.a), "B": _plain_matrix(plant.b),
                      "sample_time": float(plant.sample_time),
                      "states": [str(x) for x in plant.states]},
            "sensors": [{"name": s.name, "C": _plain_matrix(s.c), "noise": _plain_matrix(s.noise),
                         "jam": s.jam, "always_on": bool(s.always_on), "wait": int(s.wait)}
                        for s in self.sensor_list()],
            "attack": {"model": attack.model, "correlation": float(attack.correlation),
                       "inflation": float(attack.inflation)},
            "noise": {"process": _plain_matrix(self.process)},
        }
        if self.is_quadrotor:
            out["model"] = _model_dict(self.model)
        return out

    def physics_sha256(self) -> str:
        return _sha256(self.physics_dict())

    def config_sha256(self) -> str:
        return _sha256(self.to_dict())

    def with_updates(self, **changes: Any) -> "Scenario":
        """``dataclasses.replace`` and re-validate (raises UserError on bad values)."""
        try:
            data = dataclasses.replace(self, **changes).to_dict()
        except (TypeError, ValueError) as exc:
            raise UserError(f"with_updates: {_one_line(str(exc))}") from None
        return parse_config(data, source="with_updates")


def _defences_dict(sc: SimulationConfig) -> dict[str, Any]:
    """The defence keys of ``simulation`` (issue 13), only where they are set or differ
    from the defaults (so configs without them keep their hashes)."""
    out: dict[str, Any] = {}
    if sc.attack_schedule:
        out["attack_schedule"] = [{"from": float(t), "alpha": float(a)}
                                  for t, a in sc.attack_schedule]
    d = SimulationConfig()
    if (sc.adaptive_window, sc.adaptive_probe) != (d.adaptive_window, d.adaptive_probe):
        out["adaptive"] = {"window": int(sc.adaptive_window), "probe": float(sc.adaptive_probe)}
    if sc.robust is not None:
        out["robust"] = [float(sc.robust[0]), float(sc.robust[1])]
    return out


def _model_dict(mc: ModelConfig) -> dict[str, Any]:
    return {"mass": float(mc.mass), "gravity": float(mc.gravity),
            "drag": [float(x) for x in mc.drag], "inertia": [float(x) for x in mc.inertia],
            "sample_time": float(mc.sample_time)}


def _plant_dict(pc: PlantConfig) -> dict[str, Any]:
    return {"A": _plain_matrix(pc.a), "B": _plain_matrix(pc.b), "time": str(pc.time),
            "sample_time": float(pc.sample_time), "states": [str(x) for x in pc.states]}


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


def _count(k: int, what: str) -> str:
    return f"{k} {what}{'' if k == 1 else 's'}"


def _matrix_summary(m: np.ndarray) -> str:
    """'s I', 'diag [..]' or 'full b x b, eigenvalues lo .. hi'."""
    d = np.diag(m)
    if np.array_equal(m, np.diag(d)):
        if np.all(d == d[0]):
            return f"{_fmt(d[0])} I"
        return "diag [" + ", ".join(_fmt(x) for x in d) + "]"
    lam = np.linalg.eigvalsh(m)
    return f"full {m.shape[0]} x {m.shape[0]}, eigenvalues {_fmt(lam[0])} .. {_fmt(lam[-1])}"


@lru_cache(maxsize=64)
def _discretised(source: "ModelConfig | PlantConfig") -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (1), read-only (cached: the matrix exponential once per physics)."""
    if isinstance(source, ModelConfig):
        a, b = _model.linear_model(source.params())
    else:
        a, b = source.discrete()
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b


def _selection(measured: tuple[str, ...], states: tuple[str, ...]) -> np.ndarray:
    """C selecting the named states (one row per name, in order), shape (b, n)."""
    c = np.zeros((len(measured), len(states)))
    for row, name in enumerate(measured):
        c[row, states.index(name)] = 1.0
    return c


def _plain_matrix(m: Any) -> list[list[float]]:
    return [[float(x) for x in row] for row in m]


def _sha256(obj: Any) -> str:
    # json writes floats with float.__repr__ (shortest round-trip form); -0.0 never
    # occurs (parsing normalises it to 0.0), NaN/inf are impossible after validation.
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# --------------------------------------------------------------------------- helpers


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _short(text: str, limit: int = 40) -> str:
    r = repr(text)
    return r if len(r) <= limit else r[: limit - 4] + "...'"


def _describe(value: Any) -> str:
    """A short description of a YAML value that never walks a (possibly huge) container."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return f"boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        return f"string {_short(value)}"
    if isinstance(value, numbers.Integral) and abs(int(value)).bit_length() > 128:
        digits = int(abs(int(value)).bit_length() * math.log10(2)) + 1
        return f"{'a negative' if value < 0 else 'an'} integer of about {digits} digits"
    if isinstance(value, numbers.Number):
        r = repr(value)
        return r if len(r) <= 40 else r[:36] + "..."
    if isinstance(value, list):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _quiet(func, *args):
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return func(*args)


@lru_cache(maxsize=64)
def _model_checks(source: "ModelConfig | PlantConfig",
                  rows: tuple[tuple[str, ...], ...]) -> tuple[str, Any]:
    """("model" | "plant" | "measured", message) on failure, else ("ok", the names of the
    unobservable states of (A, every sensor's rows)). ``rows`` holds each sensor's
    measured state names.

    Cached: repeated parses of the same physics (round trips, sweeps over one file) skip
    the matrix exponential and the SVD.
    """
    where = "model" if isinstance(source, ModelConfig) else "plant"
    try:
        if isinstance(source, ModelConfig):
            a, b = _quiet(_model.linear_model, source.params())
            states = STATE_NAMES
        else:
            a, b = _quiet(source.discrete)
            states = source.states
    except Exception as exc:  # noqa: BLE001 - extreme parameters inside scipy
        return where, f"cannot discretise the model ({_one_line(str(exc))})"
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        if where == "model":
            return where, ("the discretised model (A, B) is not finite: check the magnitudes "
                           "of mass, drag, inertia and sample_time")
        return where, ("the discretised model (A, B) is not finite: check the magnitudes "
                       "of A, B and sample_time")
    names = tuple(dict.fromkeys(name for r in rows for name in r))
    c = _selection(names, tuple(states))
    try:
        bad = _quiet(_linalg.unobservable_states, a, c, tuple(states))
    except Exception as exc:  # noqa: BLE001
        return "measured", (f"cannot check the observability of (A, C) "
                            f"({_one_line(str(exc))}): check the model parameters")
    return "ok", tuple(bad)


class _Parser:
    """Validation with key paths; one instance per parse."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, message: str) -> "None":
        prefix = f"{self.source}: {path}: " if path else f"{self.source}: "
        raise UserError(_one_line(prefix + message))

    # ---- containers
    def mapping(self, value: Any, path: str, allowed: tuple[str, ...] | None = None,
                required: tuple[str, ...] | None = None) -> dict[str, Any]:
        """A mapping whose keys are those of :data:`keys.SPEC` at ``path`` (or
        ``allowed``), with the required ones present."""
        if allowed is None or required is None:
            spec = _keys.lookup(path)
            allowed = spec.allowed if allowed is None else allowed
            required = spec.required if required is None else required
        if not isinstance(value, dict):
            lead = "must be a mapping" if path else "the top level must be a mapping"
            self.fail(path, f"{lead} (key: value pairs), got {_describe(value)}")
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                shown = _short(key) if isinstance(key, str) else _describe(key)
                hint = ""
                close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6) \
                    if isinstance(key, str) else []
                if close:
                    hint = f" (did you mean '{close[0]}'?)"
                else:
                    hint = f" (valid keys: {', '.join(allowed)})"
                self.fail(path, f"unknown key {shown}{hint}")
        for key in required:
            if key not in value:
                self.fail(path, f"missing required key '{key}'")
        return value

    # ---- scalars
    def number(self, value: Any, path: str) -> float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            hint = ""
            if isinstance(value, str):
                try:
                    float(value)
                    hint = (" (quoted? YAML also reads exponents without a decimal point"
                            " or sign, like 1e-9 or 1.0e5, as strings: write 1.0e-9, 1.0e+5)")
                except ValueError:
                    pass
            self.fail(path, f"must be a number, got {_describe(value)}{hint}")
        try:
            x = float(value)
        except (OverflowError, ValueError, TypeError):
            self.fail(path, f"must be a finite number, got {_describe(value)}")
        if not math.isfinite(x):
            self.fail(path, f"must be a finite number, got {x}")
        return x + 0.0  # -0.0 -> 0.0

    def positive(self, value: Any, path: str) -> float:
        x = self.number(value, path)
        if x <= 0:
            self.fail(path, f"must be > 0, got {_fmt(x)}")
        return x

    def nonnegative(self, value: Any, path: str) -> float:
        x = self.number(value, path)
        if x < 0:
            self.fail(path, f"must be >= 0, got {_fmt(x)}")
        return x

    def integer(self, value: Any, path: str, minimum: int = 0, maximum: int = MAX_INT) -> int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            self.fail(path, f"must be an integer, got {_describe(value)}")
        if isinstance(value, numbers.Integral):
            i = int(value)
        else:
            try:
                x = float(value)
            except (OverflowError, ValueError, TypeError):
                self.fail(path, f"must be an integer, got {_describe(value)}")
            if not math.isfinite(x) or x != math.floor(x):
                self.fail(path, f"must be an integer, got {_describe(value)}")
            if abs(x) > MAX_INT:
                self.fail(path, f"must be at most {maximum}, got {_fmt(x)}")
            i = int(x)
        if i < minimum:
            self.fail(path, f"must be an integer >= {minimum}, got {_describe(i)}")
        if i > maximum:
            self.fail(path, f"must be at most {maximum}, got {_describe(i)}")
        return i

    def vector(self, value: Any, path: str, n: int, kind: str) -> tuple[float, ...]:
        if not isinstance(value, list):
            self.fail(path, f"must be a list of {n} numbers, got {_describe(value)}")
        if len(value) != n:
            self.fail(path, f"must be a list of {n} numbers, got {len(value)}")
        check = {"positive": self.positive, "nonnegative": self.nonnegative,
                 "any": self.number}[kind]
        return tuple(check(v, f"{path}[{i}]") for i, v in enumerate(value))

    # ---- matrices
    def matrix(self, value: Any, path: str, n: int, definite: bool, size_note: str) -> Matrix:
        """s -> s I; [d1..dn] -> diag; [[..]..] -> the matrix. SPD (definite) or PSD."""
        what = "positive definite" if definite else "positive semi-definite"
        if isinstance(value, list):
            if not value:
                self.fail(path, "must not be an empty list")
            if any(isinstance(row, list) for row in value):
                if len(value) != n:
                    self.fail(path, f"must be {n} x {n}{size_note}, got {len(value)} rows")
                for i, row in enumerate(value):
                    if not isinstance(row, list):
                        self.fail(f"{path}[{i}]", "must be a list (a matrix row), got "
                                                  f"{_describe(row)}")
                    if len(row) != n:
                        self.fail(f"{path}[{i}]", f"must be {n} x {n}{size_note}, "
                                                  f"got a row of {len(row)}")
                m = np.array([[self.number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)]
                              for i, row in enumerate(value)], dtype=float)
            else:
                if len(value) != n:
                    self.fail(path, f"a diagonal list must have {n} entries{size_note}, "
                                    f"got {len(value)}")
                m = np.diag([self.number(v, f"{path}[{i}]") for i, v in enumerate(value)])
        elif isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            m = self.number(value, path) * np.eye(n)
        else:
            self.fail(path, "must be a number (s: s*I), a list (diagonal) or a list of "
                            f"lists (the matrix), got {_describe(value)}")
        with np.errstate(all="ignore"):
            scale = float(np.max(np.abs(m)))
            asym = np.abs(m - m.T)
            if float(np.max(asym)) > SYMMETRY_RTOL * scale:
                i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
                self.fail(path, f"must be symmetric {what} (not symmetric: "
                                f"[{i}][{j}] = {_fmt(m[i, j])} but [{j}][{i}] = {_fmt(m[j, i])})")
            m = 0.5 * m + 0.5 * m.T
            try:
                lam = np.linalg.eigvalsh(m)
            except (np.linalg.LinAlgError, ValueError):
                lam = np.array([np.nan])
        if not np.all(np.isfinite(lam)):
            self.fail(path, f"must be symmetric {what} (eigenvalues not computable: "
                            "entries too large?)")
        lo, hi = float(lam[0]), float(np.max(np.abs(lam)))
        if definite:
            if lo <= 0:
                self.fail(path, f"must be symmetric positive definite (min eigenvalue {_fmt(lo)})")
            if lo <= PD_RCOND * hi:
                self.fail(path, "must be symmetric positive definite (numerically singular: "
                                f"min eigenvalue {_fmt(lo)}, max {_fmt(hi)})")
        elif lo < -PD_RCOND * hi:
            self.fail(path, f"must be symmetric positive semi-definite (min eigenvalue {_fmt(lo)})")
        return tuple(tuple(float(x) + 0.0 for x in row) for row in m)

    # ---- grids
    def axis(self, value: Any, path: str) -> tuple[float, ...]:
        """alpha, grid.p, grid.q: {start, stop, step} (inclusive), a list, or one number."""
        if isinstance(value, dict):
            self.mapping(value, path, ("start", "stop", "step"), required=("start", "stop", "step"))
            start = self.number(value["start"], f"{path}.start")
            stop = self.number(value["stop"], f"{path}.stop")
            step = self.number(value["step"], f"{path}.step")
            if step <= 0:
                self.fail(f"{path}.step", f"must be > 0, got {_fmt(step)}")
            if start < 0 or start > 1:
                self.fail(f"{path}.start", f"must be in [0, 1], got {_fmt(start)}")
            if stop < 0 or stop > 1:
                self.fail(f"{path}.stop", f"must be in [0, 1], got {_fmt(stop)}")
            if stop < start:
                self.fail(path, f"the range is empty (stop {_fmt(stop)} < start {_fmt(start)})")
            with np.errstate(all="ignore"):
                span = (stop - start) / step + 1e-9
            if not math.isfinite(span) or span + 1 > MAX_AXIS_VALUES:
                self.fail(path, f"the range has more than {MAX_AXIS_VALUES} values "
                                f"(step {_fmt(step)} is too small)")
            count = int(math.floor(span)) + 1
            values = [min(round(start + k * step, 12), stop) for k in range(count)]
            for k in range(1, count):
                if values[k] <= values[k - 1]:
                    self.fail(f"{path}.step", f"too small: values coincide after rounding "
                                              f"to 12 decimals ({values[k]})")
            return tuple(float(v) + 0.0 for v in values)
        if isinstance(value, list):
            if not value:
                self.fail(path, "must not be an empty list")
            if len(value) > MAX_AXIS_VALUES:
                self.fail(path, f"has {len(value)} values, more than {MAX_AXIS_VALUES}")
            values = []
            for i, v in enumerate(value):
                x = self.number(v, f"{path}[{i}]")
                if x < 0 or x > 1:
                    self.fail(f"{path}[{i}]", f"must be in [0, 1], got {_fmt(x)}")
                if values and x <= values[-1]:
                    self.fail(f"{path}[{i}]", "values must be strictly increasing, without "
                                              f"duplicates ({_fmt(x)} follows {_fmt(values[-1])})")
                values.append(x)
            return tuple(values)
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            x = self.number(value, path)
            if x < 0 or x > 1:
                self.fail(path, f"must be in [0, 1], got {_fmt(x)}")
            return (x,)
        self.fail(path, "must be a range {start, stop, step}, a list of numbers or a number, "
                        f"got {_describe(value)}")

    def waits(self, value: Any, path: str) -> tuple[int, ...]:
        items = value if isinstance(value, list) else [value]
        single = not isinstance(value, list)
        if not items:
            self.fail(path, "must not be an empty list")
        if len(items) > MAX_WAIT + 1:
            self.fail(path, f"has {len(items)} values, more than {MAX_WAIT + 1}")
        out: list[int] = []
        for i, v in enumerate(items):
            sub = path if single else f"{path}[{i}]"
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                self.fail(sub, f"D must be a non-negative integer, got {_describe(v)}")
            if isinstance(v, numbers.Integral):
                d = int(v)
            else:
                x = float(v)
                if not math.isfinite(x) or x != math.floor(x):
                    self.fail(sub, f"D must be a non-negative integer, got {_describe(v)}")
                d = int(x)
            if d < 0:
                self.fail(sub, f"D must be a non-negative integer, got {_describe(d)}")
            if d > MAX_WAIT:
                self.fail(sub, f"D = {_describe(d)} is too large (at most {MAX_WAIT})")
            if out and d <= out[-1]:
                self.fail(sub, f"values must be strictly increasing, without duplicates "
                               f"({d} follows {out[-1]})")
            out.append(d)
        return tuple(out)

    # ---- small kinds
    def enum(self, value: Any, path: str) -> str:
        """One of the allowed values of the key at ``path`` in :data:`keys.SPEC`."""
        allowed = _keys.lookup(path).enum
        if isinstance(value, str) and value in allowed:
            return value
        close = difflib.get_close_matches(value, allowed, n=1, cutoff=0.6) \
            if isinstance(value, str) else []
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        quoted = [f"'{v}'" for v in allowed]
        what = " or ".join(quoted) if len(quoted) == 2 else "one of " + ", ".join(quoted)
        self.fail(path, f"must be {what}, got {_describe(value)}{hint}")

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, (bool, np.bool_)):
            self.fail(path, f"must be true or false, got {_describe(value)}")
        return bool(value)

    def name(self, value: Any, path: str, what: str) -> str:
        """A sensor or state name: a letter, then letters, digits or _ (at most 40)."""
        if not isinstance(value, str) or not re.match(_keys.NAME_PATTERN, value):
            self.fail(path, f"must be a {what} name (a letter, then letters, digits or _, at "
                            f"most 40 characters), got {_describe(value)}")
        if value == "all":
            self.fail(path, f"'all' is reserved (measured: all), not a {what} name")
        return value

    def state_list(self, value: Any, path: str, states: tuple[str, ...],
                   what: str = "measured state") -> tuple[str, ...]:
        """'all', one state name or a list of distinct state names, in the order given."""
        if value == "all":
            return tuple(states)
        names = [value] if isinstance(value, str) else value
        if not isinstance(names, list):
            self.fail(path, f"must be 'all' or a list of state names, got {_describe(value)}")
        if not names:
            self.fail(path, "must name at least one state (or be 'all')")
        seen: list[str] = []
        for i, s in enumerate(names):
            sub = path if isinstance(value, str) else f"{path}[{i}]"
            if not isinstance(s, str):
                self.fail(sub, f"must be a state name, got {_describe(s)}")
            if s not in states:
                close = difflib.get_close_matches(s, states, n=1, cutoff=0.6)
                listed = ", ".join(states[:20]) + (", ..." if len(states) > 20 else "")
                valid = f"all, {listed}" if what == "measured state" else listed
                hint = f" (did you mean '{close[0]}'?)" if close else f" (valid: {valid})"
                self.fail(sub, f"unknown state {_short(s)}{hint}")
            if s in seen:
                self.fail(sub, f"duplicate {what} '{s}'")
            seen.append(s)
        return tuple(seen)

    def array(self, value: Any, path: str) -> np.ndarray:
        """A full matrix as a list of rows of finite numbers, shape (r, c), r, c >= 1."""
        if not isinstance(value, list) or not value or \
                not all(isinstance(row, list) for row in value):
            self.fail(path, f"must be a matrix: a list of rows (lists of numbers), e.g. "
                            f"[[1.0, 0.1], [0.0, 1.0]], got {_describe(value)}")
        if len(value) > MAX_PLANT_STATES:
            self.fail(path, f"has {len(value)} rows, more than {MAX_PLANT_STATES}")
        cols = len(value[0])
        for i, row in enumerate(value):
            if not row:
                self.fail(f"{path}[{i}]", "must not be an empty row")
            if len(row) != cols:
                self.fail(f"{path}[{i}]", f"has {len(row)} entries, row 0 has {cols}")
        return np.array([[self.number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)]
                         for i, row in enumerate(value)], dtype=float)

    # ---- sections
    def model(self, value: Any) -> ModelConfig:
        d = ModelConfig()
        if value is None:
            return d
        m = self.mapping(value, "model")
        return ModelConfig(
            mass=self.positive(m["mass"], "model.mass") if "mass" in m else d.mass,
            gravity=self.positive(m["gravity"], "model.gravity") if "gravity" in m else d.gravity,
            drag=self.vector(m["drag"], "model.drag", 3, "nonnegative") if "drag" in m
            else d.drag,
            inertia=self.vector(m["inertia"], "model.inertia", 3, "positive") if "inertia" in m
            else d.inertia,
            sample_time=self.positive(m["sample_time"], "model.sample_time")
            if "sample_time" in m else d.sample_time,
        )

    def plant(self, value: Any) -> PlantConfig:
        m = self.mapping(value, "plant")
        a = self.array(m["A"], "plant.A")
        n = a.shape[0]
        if a.shape != (n, n):
            self.fail("plant.A", f"must be square (n x n), got {a.shape[0]} x {a.shape[1]}")
        b = self.array(m["B"], "plant.B")
        if b.shape[0] != n:
            self.fail("plant.B", f"must have {n} rows (one per state, A is {n} x {n}), got "
                                 f"{b.shape[0]}")
        time = self.enum(m["time"], "plant.time") if "time" in m else "discrete"
        if "sample_time" in m:
            ts = self.positive(m["sample_time"], "plant.sample_time")
        elif time == "continuous":
            self.fail("plant", "time: continuous needs 'sample_time' (the zero-order-hold "
                               "step [s])")
        else:
            ts = float(_keys.lookup("plant.sample_time").default)
        if "states" in m:
            v = m["states"]
            if not isinstance(v, list):
                self.fail("plant.states", f"must be a list of {n} state names, got "
                                          f"{_describe(v)}")
            if len(v) != n:
                self.fail("plant.states", f"must name all {n} states (A is {n} x {n}), got "
                                          f"{len(v)}")
            states: list[str] = []
            for i, x in enumerate(v):
                x = self.name(x, f"plant.states[{i}]", "state")
                if x in states:
                    self.fail(f"plant.states[{i}]", f"duplicate state name '{x}'")
                states.append(x)
        else:
            states = [f"x{i + 1}" for i in range(n)]
        return PlantConfig(a=_matrix_tuple(a), b=_matrix_tuple(b), time=time, sample_time=ts,
                           states=tuple(states))

    def measured(self, value: Any, states: tuple[str, ...] = STATE_NAMES) -> tuple[str, ...]:
        if value is None:
            return tuple(states)
        return self.state_list(value, "measured", states)

    def sensors(self, value: Any, states: tuple[str, ...]) -> tuple[SensorConfig, ...]:
        path = "sensors"
        if not isinstance(value, list):
            self.fail(path, "must be a list of sensors (mappings with name, measured, noise), "
                            f"got {_describe(value)}")
        out: list[SensorConfig] = []
        for i, item in enumerate(value):
            sp = f"{path}[{i}]"
            m = self.mapping(item, sp)
            name = self.name(m["name"], f"{sp}.name", "sensor")
            for k, other in enumerate(out):
                if other.name == name:
                    self.fail(f"{sp}.name", f"duplicate sensor name '{name}' (also "
                                            f"sensors[{k}])")
            measured = self.state_list(m["measured"], f"{sp}.measured", states)
            b = len(measured)
            noise = self.matrix(m["noise"], f"{sp}.noise", b, True,
                                f" (one row per measured state, {b})")
            jam = self.enum(m["jam"], f"{sp}.jam") if "jam" in m else "none"
            always_on = self.boolean(m["always_on"], f"{sp}.always_on") \
                if "always_on" in m else False
            wait = 0
            if "wait" in m:
                if always_on:
                    self.fail(f"{sp}.wait", "an always_on sensor measures at every step; "
                                            "wait does not apply to it")
                wait = self.integer(m["wait"], f"{sp}.wait", 0, MAX_WAIT)
            out.append(SensorConfig(name=name, measured=measured, noise=noise, jam=jam,
                                    always_on=always_on, wait=wait))
        selectable = [i for i, s in enumerate(out) if not s.always_on]
        if not MIN_SELECTABLE <= len(selectable) <= MAX_SELECTABLE:
            want = (f"exactly {MIN_SELECTABLE}" if MIN_SELECTABLE == MAX_SELECTABLE
                    else f"{MIN_SELECTABLE} to {MAX_SELECTABLE}")
            self.fail(path, f"needs {want} selectable sensors (not always_on), the S1 and S2 "
                            f"of p and q, got {len(selectable)}"
                      + (f" ({', '.join(out[i].name for i in selectable)})" if selectable
                         else ""))
        s2 = selectable[1]
        if isinstance(value[s2], dict) and "wait" in value[s2]:
            self.fail(f"{path}[{s2}].wait", f"sensor '{out[s2].name}' is S2, whose wait is the "
                                           "scenario's `wait` axis (the top-level key wait, "
                                           "the paper's D): give it there, not here")
        return tuple(out)

    def attack(self, value: Any, jams: dict[str, str]) -> AttackConfig | None:
        """``jams``: sensor name -> jam kind. None when the key is absent."""
        m = {} if value is None else self.mapping(value, "attack")
        model = self.enum(m["model"], "attack.model") if "model" in m else "bernoulli"
        correlation = inflation = None
        if "correlation" in m:
            if model != "bursty":
                self.fail("attack.correlation", "applies only to model: bursty (bernoulli "
                                                "jamming has no memory)")
            correlation = self.number(m["correlation"], "attack.correlation")
            if not 0 <= correlation < 1:
                self.fail("attack.correlation", f"must be in [0, 1), got {_fmt(correlation)}")
        elif model == "bursty":
            self.fail("attack", "model: bursty needs 'correlation' (c in [0, 1): "
                                "P(jammed next | jammed) = alpha + c (1 - alpha))")
        noisy = [name for name, jam in jams.items() if jam == "noise"]
        if "inflation" in m:
            inflation = self.number(m["inflation"], "attack.inflation")
            if inflation <= 1:
                self.fail("attack.inflation", f"must be > 1, got {_fmt(inflation)}")
            if not noisy:
                self.fail("attack.inflation", "applies only to a sensor with jam: noise, and "
                                              "no sensor has it")
        elif noisy:
            where = "attack" if value is not None else "sensors"
            self.fail(where, f"sensor '{noisy[0]}' has jam: noise, which needs "
                             "attack.inflation (> 1, its covariance factor while jammed)")
        if value is None:
            return None
        return AttackConfig(model=model, correlation=correlation, inflation=inflation)

    def physics(self, source: "ModelConfig | PlantConfig",
                rows: tuple[tuple[str, ...], ...], path: str) -> None:
        """The discretised model must be finite and (A, every sensor's rows) observable."""
        status, detail = _model_checks(source, rows)
        if status in ("model", "plant"):
            self.fail(status, detail)
        if status == "measured":
            self.fail(path, detail)
        if detail:  # the unobservable states
            what = "(A, C)" if path == "measured" else "(A, the rows of every sensor)"
            self.fail(path, f"{what} is unobservable in {', '.join(detail)}: "
                            "J would be infinite for every policy")

    def exclusions(self, top: dict[str, Any]) -> None:
        def present(dotted: str) -> bool:
            node: Any = top
            for part in dotted.split("."):
                if not isinstance(node, dict) or part not in node:
                    return False
                node = node[part]
            return True

        for key, other, why in _keys.EXCLUSIVE:
            if present(key) and present(other):
                self.fail(other, f"cannot be used together with '{key}' ({why})")

    def simulation(self, value: Any, plant: _scenario.Plant, quadrotor: bool) -> SimulationConfig:
        d = SimulationConfig()
        n, m_in, sample_time = plant.n_states, plant.b.shape[1], plant.sample_time
        s = {} if value is None else self.mapping(value, "simulation")
        r = {}
        if s.get("reference") is not None:
            r = self.mapping(s["reference"], "simulation.reference")
        states: tuple[str, ...] = d.states if quadrotor else ()
        if "states" in r:
            path = "simulation.reference.states"
            v = r["states"]
            if not isinstance(v, list) or not 2 <= len(v) <= 3:
                self.fail(path, f"must be a list of 2 or 3 state names (the plane or space of "
                                f"the circle), got {_describe(v)}")
            states = self.state_list(v, path, plant.states, what="reference state")
        if "center" in r:
            v = r["center"]
            k = len(states) if states else (len(v) if isinstance(v, list)
                                            and len(v) in (2, 3) else 3)
            center = self.vector(v, "simulation.reference.center", k, "any")
        else:
            k = len(states) if states else 3
            center = d.center[:k] if quadrotor else (0.0,) * k
        radius = self.positive(r["radius"], "simulation.reference.radius") \
            if "radius" in r else d.radius
        period = self.positive(r["period"], "simulation.reference.period") \
            if "period" in r else d.period
        duration = d.duration
        if "duration" in s:
            duration = self.positive(s["duration"], "simulation.duration")
        if duration < sample_time:
            key = "model.sample_time" if quadrotor else "plant.sample_time"
            self.fail("simulation.duration", f"must be at least {key} "
                                             f"({_fmt(sample_time)} s), got {_fmt(duration)}")
        qw, rw = (d.state_weight, d.input_weight) if quadrotor else (_eye(n), _eye(m_in))
        if s.get("weights") is not None:
            w = self.mapping(s["weights"], "simulation.weights")
            if "state" in w:
                qw = self.matrix(w["state"], "simulation.weights.state", n, True,
                                 f" (Q, one row per state, {n})")
            if "input" in w:
                rw = self.matrix(w["input"], "simulation.weights.input", m_in, True,
                                 f" (R, one row per input, {m_in})")
        runs = self.integer(s["runs"], "simulation.runs", 1) if "runs" in s else d.runs
        seed = self.integer(s["seed"], "simulation.seed", 0) if "seed" in s else d.seed
        sim_plant = self.enum(s["plant"], "simulation.plant") if "plant" in s else d.plant
        if sim_plant == "nonlinear" and not quadrotor:
            self.fail("simulation.plant", "nonlinear simulates the quadrotor's rigid body "
                                          "(eqs. 25-26); this scenario has a `plant`: use linear")
        alpha = d.alpha
        if "alpha" in s:
            alpha = self.number(s["alpha"], "simulation.alpha")
            if not 0 <= alpha <= 1:
                self.fail("simulation.alpha", f"must be in [0, 1], got {_fmt(alpha)}")
        wait = self.integer(s["wait"], "simulation.wait", 0, MAX_WAIT) if "wait" in s else d.wait
        return SimulationConfig(center=center, radius=radius, period=period, duration=duration,
                                state_weight=qw, input_weight=rw, runs=runs, seed=seed,
                                plant=sim_plant, states=states, alpha=alpha, wait=wait,
                                **self.defences(s, duration))

    def defences(self, s: dict[str, Any], duration: float) -> dict[str, Any]:
        """simulation.attack_schedule, simulation.adaptive.{window, probe} and
        simulation.robust (issue 13) -> SimulationConfig fields."""
        d = SimulationConfig()
        out: dict[str, Any] = {}
        if s.get("attack_schedule") is not None:
            key = "simulation.attack_schedule"
            value = s["attack_schedule"]
            if not isinstance(value, list) or not value:
                self.fail(key, "must be a non-empty list of {from: SECONDS, alpha: A}, got "
                               f"{_describe(value)}")
            segs = []
            for i, seg in enumerate(value):
                m = self.mapping(seg, f"{key}[{i}]", ("from", "alpha"))
                for k in ("from", "alpha"):
                    if k not in m:
                        self.fail(f"{key}[{i}]", f"missing required key '{k}'")
                t = self.nonnegative(m["from"], f"{key}[{i}].from")
                a = self.number(m["alpha"], f"{key}[{i}].alpha")
                if not 0.0 <= a <= 1.0:
                    self.fail(f"{key}[{i}].alpha", f"must be in [0, 1], got {_fmt(a)}")
                if i == 0 and t != 0.0:
                    self.fail(f"{key}[0].from", f"the schedule must start at 0 s, got {_fmt(t)}")
                if i > 0 and t <= segs[-1][0]:
                    self.fail(f"{key}[{i}].from", f"must be after the previous segment's "
                                                  f"{_fmt(segs[-1][0])} s, got {_fmt(t)}")
                if t >= duration:
                    self.fail(f"{key}[{i}].from", f"{_fmt(t)} s is not before the end of the "
                                                  f"flight (simulation.duration = {_fmt(duration)} s)")
                segs.append((t, a))
            out["attack_schedule"] = tuple(segs)
        if s.get("adaptive") is not None:
            m = self.mapping(s["adaptive"], "simulation.adaptive", ("window", "probe"))
            out["adaptive_window"] = (self.integer(m["window"], "simulation.adaptive.window", 1,
                                                   1_000_000) if "window" in m
                                      else d.adaptive_window)
            if "probe" in m:
                probe = self.number(m["probe"], "simulation.adaptive.probe")
                if not 0.0 <= probe < 1.0:
                    self.fail("simulation.adaptive.probe", f"must be in [0, 1), got {_fmt(probe)}")
                out["adaptive_probe"] = probe
        if s.get("robust") is not None:
            key = "simulation.robust"
            value = s["robust"]
            if not isinstance(value, list) or len(value) != 2:
                self.fail(key, f"must be a list [LOW, HIGH], got {_describe(value)}")
            low, high = (self.number(v, f"{key}[{i}]") for i, v in enumerate(value))
            if not 0.0 <= low <= high <= 1.0:
                self.fail(key, f"need 0 <= LOW <= HIGH <= 1, got [{_fmt(low)}, {_fmt(high)}]")
            out["robust"] = (low, high)
        return out

    def scenario(self, data: Any) -> Scenario:
        if data is None:
            self.fail("", "the config is empty (expected a mapping with at least 'name')")
        top = self.mapping(data, "")
        name = top["name"]
        if not isinstance(name, str) or not name.strip():
            self.fail("name", f"must be a non-empty string, got {_describe(name)}")
        if len(name) > 200 or any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
            self.fail("name", "must be a single line of at most 200 characters")
        self.exclusions(top)

        mc, pc = ModelConfig(), None
        if "plant" in top:
            pc = self.plant(top["plant"])
            states = pc.states
        else:
            mc = self.model(top.get("model"))
            states = STATE_NAMES
        n = len(states)
        sensors = None
        measured: tuple[str, ...] = ()
        if "sensors" in top:
            sensors = self.sensors(top["sensors"], states)
            self.physics(pc or mc, tuple(s.measured for s in sensors), "sensors")
            jams = {s.name: s.jam for s in sensors}
        else:
            measured = self.measured(top.get("measured"), states)
            self.physics(pc or mc, (measured,), "measured")
            jams = {"gps": "loss", "camera": "none"}
        attack = self.attack(top.get("attack"), jams)
        b = len(measured)

        noise = {}
        if top.get("noise") is not None:
            noise = self.mapping(top["noise"], "noise")
        note_n = f" (one row per state, {n})"
        note_b = f" (one row per measured state, {b})"
        process = self.matrix(noise.get("process", 1.0), "noise.process", n, True, note_n)
        gps = camera = ()
        if sensors is None:
            gps = self.matrix(noise.get("gps", 1.0), "noise.gps", b, True, note_b)
            camera = self.matrix(noise.get("camera", 4.0), "noise.camera", b, True, note_b)
        initial = self.matrix(noise.get("initial", 1.0), "noise.initial", n, False, note_n)

        wait = self.waits(top["wait"], "wait") if "wait" in top else (0, 1, 2)
        alpha = self.axis(top["alpha"], "alpha") if "alpha" in top else _paper_range()
        p = q = _paper_range()
        if top.get("grid") is not None:
            g = self.mapping(top["grid"], "grid")
            if "p" in g:
                p = self.axis(g["p"], "grid.p")
            if "q" in g:
                q = self.axis(g["q"], "grid.q")
        nbytes = len(wait) * len(alpha) * len(p) * len(q) * 8
        if nbytes > MAX_GRID_BYTES:
            self.fail("grid", f"the sweep is too large for memory: {len(wait)} x {len(alpha)} "
                              f"x {len(p)} x {len(q)} (D x alpha x p x q) points need "
                              f"{nbytes / 2**30:.1f} GiB, more than "
                              f"{MAX_GRID_BYTES / 2**30:.0f} GiB")

        tol, max_iter = 1e-9, 100_000
        if top.get("solver") is not None:
            sv = self.mapping(top["solver"], "solver")
            if "tol" in sv:
                tol = self.number(sv["tol"], "solver.tol")
                if not 0 < tol <= 1e-3:
                    self.fail("solver.tol", f"must be in (0, 1e-3], got {_fmt(tol)}")
            if "max_iter" in sv:
                max_iter = self.integer(sv["max_iter"], "solver.max_iter", 1)

        scenario = Scenario(name=name, model=mc, measured=measured, process=process, gps=gps,
                            camera=camera, initial=initial, wait=wait, alpha=alpha, p=p, q=q,
                            tol=tol, max_iter=max_iter, plant_config=pc, sensors=sensors,
                            attack=attack)
        sim = self.simulation(top.get("simulation"), scenario.plant(), pc is None)
        return dataclasses.replace(scenario, simulation=sim)


def _matrix_tuple(m: np.ndarray) -> Matrix:
    return tuple(tuple(float(x) + 0.0 for x in row) for row in m)


# --------------------------------------------------------------------------- public API


def parse_config(data: object, source: str = "<config>") -> Scenario:
    """Validate plain data (as from ``yaml.safe_load``) into a Scenario; raises UserError."""
    source = _one_line(str(source))
    try:
        return _Parser(source).scenario(data)
    except UserError:
        raise
    except RecursionError:
        raise UserError(f"{source}: the config is nested too deeply") from None
    except Exception as exc:  # noqa: BLE001 - safety net: never a traceback for a config
        raise UserError(f"{source}: internal error while validating the config "
                        f"({type(exc).__name__}: {_one_line(str(exc))})") from None


_SAFE_TAG_PREFIX = "tag:yaml.org,2002:"
_TAG_RE = re.compile(r"tag '([^']*)'")


def _yaml_error(source: str, exc: yaml.YAMLError) -> UserError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc)
    if isinstance(exc, yaml.constructor.ConstructorError):
        m = _TAG_RE.search(problem or "")
        if m:
            tag = m.group(1)
            if tag.startswith(_SAFE_TAG_PREFIX):
                tag = "!!" + tag[len(_SAFE_TAG_PREFIX):]
            return UserError(_one_line(f"{source}: {where}YAML tag '{tag}' is not allowed "
                                       "(only plain data: mappings, lists, numbers, strings)"))
        return UserError(_one_line(f"{source}: {where}invalid YAML value: {problem}"))
    context = getattr(exc, "context", None)
    extra = f" ({context})" if context else ""
    return UserError(_one_line(f"{source}: {where}YAML syntax error: {problem}{extra}"))


def _check_duplicate_keys(node: yaml.Node, source: str) -> None:
    """Refuse a mapping that repeats a key (yaml would silently keep the last one)."""
    stack: list[tuple[yaml.Node, str]] = [(node, "")]
    seen_nodes: set[int] = set()
    while stack:
        cur, path = stack.pop()
        if id(cur) in seen_nodes:
            continue
        seen_nodes.add(id(cur))
        if isinstance(cur, yaml.MappingNode):
            keys: set[tuple[str, str]] = set()
            for k, v in cur.value:
                if isinstance(k, yaml.ScalarNode):
                    ident = (k.tag, k.value)
                    if k.tag != _SAFE_TAG_PREFIX + "merge" and ident in keys:
                        where = f"{path}: " if path else ""
                        raise UserError(_one_line(
                            f"{source}: {where}line {k.start_mark.line + 1}: duplicate key "
                            f"{_short(k.value)}"))
                    keys.add(ident)
                    sub = f"{path}.{k.value}" if path else str(k.value)
                else:
                    sub = path
                stack.append((k, path))
                stack.append((v, sub))
        elif isinstance(cur, yaml.SequenceNode):
            for i, v in enumerate(cur.value):
                stack.append((v, f"{path}[{i}]"))


def loads_config(text: str, source: str = "<string>") -> Scenario:
    """Parse YAML text (safe_load only) and validate it; raises UserError."""
    source = _one_line(str(source))
    # This is yaml.safe_load(text) split in its two halves (yaml.load with SafeLoader:
    # get_single_node, then construct_document) so that duplicate keys can be refused on
    # the node tree in between without parsing twice. Only SafeLoader constructors run.
    try:  # the reader checks characters already here (NUL, other control characters)
        loader = yaml.SafeLoader(text)
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from None
    try:
        node = loader.get_single_node()  # nodes only, nothing constructed
        if node is None:
            raise UserError(f"{source}: the file is empty (expected a YAML mapping with at "
                            "least 'name')")
        _check_duplicate_keys(node, source)
        data = loader.construct_document(node)
    except UserError:
        raise
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from None
    except RecursionError:
        raise UserError(f"{source}: the YAML is nested too deeply") from None
    except (ValueError, TypeError, OverflowError, MemoryError) as exc:
        raise UserError(f"{source}: invalid YAML ({_one_line(str(exc))})") from None
    finally:
        loader.dispose()
    return parse_config(data, source)


def load_config(path: str | os.PathLike) -> Scenario:
    """Read, parse and validate a YAML scenario file; raises UserError."""
    try:
        fspath = os.fspath(path)
    except TypeError:
        raise UserError(f"{_describe(path)}: not a file path") from None
    source = _one_line(os.fsdecode(fspath))
    if os.path.isdir(fspath):
        raise UserError(f"{source}: is a directory, not a config file")
    try:
        with open(fspath, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise UserError(f"{source}: no such file") from None
    except PermissionError:
        raise UserError(f"{source}: cannot read the file (permission denied)") from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise UserError(_one_line(f"{source}: cannot read the file ({reason})")) from None
    if len(raw) > MAX_FILE_BYTES:
        raise UserError(f"{source}: the file is larger than {MAX_FILE_BYTES // 2**20} MiB; "
                        "not a scenario file?")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise UserError(f"{source}: line {line}: not valid UTF-8 (byte 0x{raw[exc.start]:02x} "
                        f"at offset {exc.start})") from None
    return loads_config(text, source)


@lru_cache(maxsize=1)
def default_scenario() -> Scenario:
    """The paper's Fig. 2 scenario, built from the defaults in this module."""
    return parse_config({"name": "paper-fig2"}, source="<default>")
