"""Scenario files: YAML -> a frozen, validated :class:`Scenario`.

The YAML is read with ``yaml.safe_load`` only (tags that would construct Python objects
are refused, never executed). Every problem with the input raises
:class:`~securetrack_cli.errors.UserError` with one line naming the file, the key path
and what is wrong, e.g.::

    config.yaml: noise.gps: must be symmetric positive definite (min eigenvalue -0.5)

Every key is optional except ``name``; the defaults are the paper's scenario (Section V,
Fig. 2). The numerical core never imports this module; this module imports the core.
See ``docs/config-keys.md`` for the table of keys.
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

from . import model as _model
from .bound import EstimationProblem
from .errors import UserError
from .scenario import System
from .model import N_INPUTS, N_STATES, STATE_NAMES, QuadrotorParams

Matrix = tuple[tuple[float, ...], ...]

#: Refuse sweeps whose result array (n_D * n_alpha * n_p * n_q float64) exceeds this.
MAX_GRID_BYTES = 4 * 2**30
#: Most values one alpha/p/q axis may have (a range is refused before it is built).
MAX_AXIS_VALUES = 1_000_000
#: Largest camera wait D (the Markov chain has D + 3 modes).
MAX_WAIT = 1000
#: Largest integer accepted for runs, seed, max_iter (numpy int64).
MAX_INT = 2**63 - 1
#: Config files larger than this are refused unread.
MAX_FILE_BYTES = 10 * 2**20
#: Relative asymmetry tolerated in a covariance/weight matrix (it is then symmetrised).
SYMMETRY_RTOL = 1e-12
#: A positive definite matrix must have lambda_min > PD_RCOND * lambda_max.
PD_RCOND = 1e-12
PLANTS = ("linear", "nonlinear")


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

    # ---- numerical views
    def matrices(self) -> dict[str, np.ndarray]:
        """A, B (eq. 1), C (eqs. 2-3), W, V1, V2, X0 as fresh float arrays."""
        a, b = _model.linear_model(self.model.params())
        return {
            "A": a, "B": b, "C": _model.output_matrix(list(self.measured)),
            "W": np.array(self.process, dtype=float),
            "V1": np.array(self.gps, dtype=float),
            "V2": np.array(self.camera, dtype=float),
            "X0": np.array(self.initial, dtype=float),
        }

    def problem(self) -> EstimationProblem:
        m = self.matrices()
        return EstimationProblem(m["A"], m["W"], m["C"], m["V1"], m["V2"])

    def system(self) -> System:
        """The estimation side of the MJLS (plant, sensors, attacker) for the bound."""
        m = self.matrices()
        return System.paper(m["A"], m["W"], m["C"], m["V1"], m["V2"])

    # ---- serialisation
    def to_dict(self) -> dict[str, Any]:
        """The full resolved config in the YAML schema, plain Python types only."""
        mc, sc = self.model, self.simulation
        return {
            "name": str(self.name),
            "model": _model_dict(mc),
            "measured": [str(s) for s in self.measured],
            "noise": {
                "process": _plain_matrix(self.process),
                "gps": _plain_matrix(self.gps),
                "camera": _plain_matrix(self.camera),
                "initial": _plain_matrix(self.initial),
            },
            "wait": [int(d) for d in self.wait],
            "alpha": [float(x) for x in self.alpha],
            "grid": {"p": [float(x) for x in self.p], "q": [float(x) for x in self.q]},
            "solver": {"tol": float(self.tol), "max_iter": int(self.max_iter)},
            "simulation": {
                "reference": {"center": [float(x) for x in sc.center],
                              "radius": float(sc.radius), "period": float(sc.period)},
                "duration": float(sc.duration),
                "weights": {"state": _plain_matrix(sc.state_weight),
                            "input": _plain_matrix(sc.input_weight)},
                "runs": int(sc.runs),
                "seed": int(sc.seed),
                "plant": str(sc.plant),
                **_defences_dict(sc),
            },
        }

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def physics_dict(self) -> dict[str, Any]:
        """What determines the bound apart from D, alpha, the grid and the solver."""
        return {
            "model": _model_dict(self.model),
            "measured": [str(s) for s in self.measured],
            "noise": {"process": _plain_matrix(self.process), "gps": _plain_matrix(self.gps),
                      "camera": _plain_matrix(self.camera)},
        }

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


@lru_cache(maxsize=64)
def _model_checks(mc: ModelConfig, measured: tuple[str, ...]) -> tuple[str, Any]:
    """("model" | "measured", message) on failure, else ("ok", unobservable state names).

    Cached: repeated parses of the same physics (round trips, sweeps over one file) skip
    the matrix exponential and the SVD.
    """
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a, b = _model.linear_model(mc.params())
    except Exception as exc:  # noqa: BLE001 - extreme parameters inside scipy
        return "model", f"cannot discretise the model ({_one_line(str(exc))})"
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return "model", ("the discretised model (A, B) is not finite: check the magnitudes "
                         "of mass, drag, inertia and sample_time")
    c = _model.output_matrix(list(measured))
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bad = _model.unobservable_states(a, c)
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
    def mapping(self, value: Any, path: str, allowed: tuple[str, ...],
                required: tuple[str, ...] = ()) -> dict[str, Any]:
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

    # ---- sections
    def model(self, value: Any) -> ModelConfig:
        d = ModelConfig()
        if value is None:
            return d
        path = "model"
        m = self.mapping(value, path, ("mass", "gravity", "drag", "inertia", "sample_time"))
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

    def measured(self, value: Any) -> tuple[str, ...]:
        path = "measured"
        if value is None or value == "all":
            return STATE_NAMES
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
            if s not in STATE_NAMES:
                close = difflib.get_close_matches(s, STATE_NAMES, n=1, cutoff=0.6)
                hint = f" (did you mean '{close[0]}'?)" if close else \
                    f" (valid: all, {', '.join(STATE_NAMES)})"
                self.fail(sub, f"unknown state {_short(s)}{hint}")
            if s in seen:
                self.fail(sub, f"duplicate measured state '{s}'")
            seen.append(s)
        return tuple(seen)

    def physics(self, mc: ModelConfig, measured: tuple[str, ...]) -> None:
        """The discretised model must be finite and (A, C) observable."""
        status, detail = _model_checks(mc, measured)
        if status == "model":
            self.fail("model", detail)
        if status == "measured":
            self.fail("measured", detail)
        if detail:  # the unobservable states
            self.fail("measured", f"(A, C) is unobservable in {', '.join(detail)}: "
                                  "J would be infinite for every policy")

    def simulation(self, value: Any, sample_time: float) -> SimulationConfig:
        d = SimulationConfig()
        if value is None:
            return d
        path = "simulation"
        s = self.mapping(value, path, ("reference", "duration", "weights", "runs", "seed",
                                       "plant", "attack_schedule", "adaptive", "robust"))
        center, radius, period = d.center, d.radius, d.period
        if s.get("reference") is not None:
            r = self.mapping(s["reference"], "simulation.reference",
                             ("center", "radius", "period"))
            if "center" in r:
                center = self.vector(r["center"], "simulation.reference.center", 3, "any")
            if "radius" in r:
                radius = self.positive(r["radius"], "simulation.reference.radius")
            if "period" in r:
                period = self.positive(r["period"], "simulation.reference.period")
        duration = d.duration
        if "duration" in s:
            duration = self.positive(s["duration"], "simulation.duration")
        if duration < sample_time:
            self.fail("simulation.duration", f"must be at least model.sample_time "
                                             f"({_fmt(sample_time)} s), got {_fmt(duration)}")
        qw, rw = d.state_weight, d.input_weight
        if s.get("weights") is not None:
            w = self.mapping(s["weights"], "simulation.weights", ("state", "input"))
            if "state" in w:
                qw = self.matrix(w["state"], "simulation.weights.state", N_STATES, True,
                                 " (Q, one row per state)")
            if "input" in w:
                rw = self.matrix(w["input"], "simulation.weights.input", N_INPUTS, True,
                                 " (R, one row per input)")
        runs = self.integer(s["runs"], "simulation.runs", 1) if "runs" in s else d.runs
        seed = self.integer(s["seed"], "simulation.seed", 0) if "seed" in s else d.seed
        plant = d.plant
        if "plant" in s:
            plant = s["plant"]
            if not isinstance(plant, str) or plant not in PLANTS:
                close = difflib.get_close_matches(str(plant), PLANTS, n=1, cutoff=0.6) \
                    if isinstance(plant, str) else []
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.fail("simulation.plant", f"must be 'linear' or 'nonlinear', got "
                                              f"{_describe(plant)}{hint}")
        return SimulationConfig(center=center, radius=radius, period=period, duration=duration,
                                state_weight=qw, input_weight=rw, runs=runs, seed=seed,
                                plant=plant, **self.defences(s, duration))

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
        top = self.mapping(data, "", ("name", "model", "measured", "noise", "wait", "alpha",
                                      "grid", "solver", "simulation"), required=("name",))
        name = top["name"]
        if not isinstance(name, str) or not name.strip():
            self.fail("name", f"must be a non-empty string, got {_describe(name)}")
        if len(name) > 200 or any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
            self.fail("name", "must be a single line of at most 200 characters")

        mc = self.model(top.get("model"))
        measured = self.measured(top.get("measured"))
        self.physics(mc, measured)
        b = len(measured)

        noise = {}
        if top.get("noise") is not None:
            noise = self.mapping(top["noise"], "noise", ("process", "gps", "camera", "initial"))
        note_n = f" (one row per state, {N_STATES})"
        note_b = f" (one row per measured state, {b})"
        process = self.matrix(noise.get("process", 1.0), "noise.process", N_STATES, True, note_n)
        gps = self.matrix(noise.get("gps", 1.0), "noise.gps", b, True, note_b)
        camera = self.matrix(noise.get("camera", 4.0), "noise.camera", b, True, note_b)
        initial = self.matrix(noise.get("initial", 1.0), "noise.initial", N_STATES, False,
                              note_n)

        wait = self.waits(top["wait"], "wait") if "wait" in top else (0, 1, 2)
        alpha = self.axis(top["alpha"], "alpha") if "alpha" in top else _paper_range()
        p = q = _paper_range()
        if top.get("grid") is not None:
            g = self.mapping(top["grid"], "grid", ("p", "q"))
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
            sv = self.mapping(top["solver"], "solver", ("tol", "max_iter"))
            if "tol" in sv:
                tol = self.number(sv["tol"], "solver.tol")
                if not 0 < tol <= 1e-3:
                    self.fail("solver.tol", f"must be in (0, 1e-3], got {_fmt(tol)}")
            if "max_iter" in sv:
                max_iter = self.integer(sv["max_iter"], "solver.max_iter", 1)

        sim = self.simulation(top.get("simulation"), mc.sample_time)
        return Scenario(name=name, model=mc, measured=measured, process=process, gps=gps,
                        camera=camera, initial=initial, wait=wait, alpha=alpha, p=p, q=q,
                        tol=tol, max_iter=max_iter, simulation=sim)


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
