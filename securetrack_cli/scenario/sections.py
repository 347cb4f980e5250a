"""The sections of a scenario file, one function each: raw YAML data -> config dataclasses.

Each function takes the :class:`~.reader.Reader` of the file and the section's value
(None when the key is absent) and returns its frozen config (:mod:`scenario`) with every
default filled in; :func:`scenario` reads the whole file. Which keys a mapping may have,
which are required, the allowed values of enumerations and the mutually exclusive keys
come from the table :data:`keys.SPEC` (which also generates the JSON Schema, ``securetrack
schema``); the checks here are those a schema cannot express: matrix sizes that depend on
other keys, a finite discretised model and an observable (A, C) (assumption A1), the
number of selectable sensors (Remark 2), the defence schedule within the flight.
See ``docs/config-keys.md`` for the table of keys.
"""
from __future__ import annotations

import dataclasses
import warnings
from functools import lru_cache
from typing import Any

import numpy as np

from . import integrity as _integrity
from . import keys as _keys
from . import study as _study
from ..model import linalg as _linalg
from ..model.quadrotor import STATE_NAMES
from ..model.system import Plant, selection_matrix
from .keys import MAX_WAIT
from .reader import Matrix, Reader, describe, fmt, one_line
from .scenario import (
    PAPER_SENSORS, AttackConfig, ModelConfig, PlantConfig, Scenario, SensorConfig,
    SimulationConfig, StrategicConfig, identity, paper_sensors,
)

#: Refuse sweeps whose result array (n_D * n_alpha * n_p * n_q float64) exceeds this.
MAX_GRID_BYTES = 4 * 2**30
#: Most selectable sensors (not always_on) a scenario may have: S1, S2, ... (Remark 2;
#: `sweep` takes exactly two, `optimize` any number up to this).
MAX_SELECTABLE = 4
#: Fewest selectable sensors (p and q need two).
MIN_SELECTABLE = 2
#: The keys of ``simulation`` that simulate's options set as well (:func:`options`).
OPTIONS = ("alpha", "wait", "runs", "seed", "plant", "controller", "estimator")


def _paper_range() -> tuple[float, ...]:
    return tuple(round(k * 0.01, 12) for k in range(101))


def _matrix_tuple(m: np.ndarray) -> Matrix:
    return tuple(tuple(float(x) + 0.0 for x in row) for row in m)


def _quiet(func, *args):
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return func(*args)


#: The largest log10 of ||A||^(n-1) ||B|| the rank tests take: their Gram products square
#: it, and float64 ends near 1e308.
_MAX_KRYLOV_LOG10 = 150.0


def _krylov_magnitude(a: np.ndarray, b: np.ndarray) -> float:
    """log10 of a bound on ||A||^(n-1) max(||B||, 1) (||M|| <= size x its largest entry,
    ||A|| taken at least 1): how large the controllability and observability matrices'
    entries can be."""
    with np.errstate(all="ignore"):
        na = max(float(np.abs(a).max(initial=0.0)) * a.shape[0], 1.0)
        nb = max(float(np.abs(b).max(initial=0.0)) * max(b.shape), 1.0)
    return (a.shape[0] - 1) * np.log10(na) + np.log10(nb)


@lru_cache(maxsize=64)
def _model_checks(source: "ModelConfig | PlantConfig",
                  rows: tuple[tuple[str, ...], ...]) -> tuple[str, Any]:
    """("model" | "plant" | "measured", message) on failure, else ("ok", the names of the
    unobservable states of (A, every sensor's rows)). ``rows`` holds each sensor's
    measured state names.

    Cached: repeated parses of the same physics (round trips, sweeps over one file) skip
    the matrix exponential and the SVD.
    """
    where = source.key
    try:
        a, b = _quiet(source.discrete)
    except Exception as exc:  # noqa: BLE001 - extreme parameters inside scipy
        return where, f"cannot discretise the model ({one_line(str(exc))})"
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        given = "mass, drag, inertia" if where == "model" else "A, B"
        return where, ("the discretised model (A, B) is not finite: check the magnitudes "
                       f"of {given} and sample_time")
    scale = _krylov_magnitude(a, b)
    if scale > _MAX_KRYLOV_LOG10:
        given = "mass, drag, inertia" if where == "model" else "A, B"
        return where, (f"the discretised model is too large to analyse in float64 (the "
                       f"powers of A times B reach about 1e{scale:.0f}): check the magnitudes "
                       f"of {given} and sample_time, or rescale the units")
    states = tuple(source.states)
    names = tuple(dict.fromkeys(name for r in rows for name in r))
    c = selection_matrix(names, states)
    try:
        bad = _quiet(_linalg.unobservable_states, a, c, states)
    except Exception as exc:  # noqa: BLE001
        return "measured", (f"cannot check the observability of (A, C) "
                            f"({one_line(str(exc))}): check the model parameters")
    return "ok", tuple(bad)


# --------------------------------------------------------------------------- sections


def model(r: Reader, value: Any) -> ModelConfig:
    """Key ``model``: the quadrotor's physical parameters."""
    d = ModelConfig()
    if value is None:
        return d
    m = r.mapping(value, "model")
    return ModelConfig(
        mass=r.positive(m["mass"], "model.mass") if "mass" in m else d.mass,
        gravity=r.positive(m["gravity"], "model.gravity") if "gravity" in m else d.gravity,
        drag=r.vector(m["drag"], "model.drag", 3, "nonnegative") if "drag" in m
        else d.drag,
        inertia=r.vector(m["inertia"], "model.inertia", 3, "positive") if "inertia" in m
        else d.inertia,
        sample_time=r.positive(m["sample_time"], "model.sample_time")
        if "sample_time" in m else d.sample_time,
    )


def plant(r: Reader, value: Any) -> PlantConfig:
    """Key ``plant``: A (n x n), B (n x m), time, sample_time and the state names."""
    m = r.mapping(value, "plant")
    a = r.array(m["A"], "plant.A")
    n = a.shape[0]
    if a.shape != (n, n):
        r.fail("plant.A", f"must be square (n x n), got {a.shape[0]} x {a.shape[1]}")
    b = r.array(m["B"], "plant.B")
    if b.shape[0] != n:
        r.fail("plant.B", f"must have {n} rows (one per state, A is {n} x {n}), got "
                          f"{b.shape[0]}")
    time = r.enum(m["time"], "plant.time") if "time" in m else "discrete"
    if "sample_time" in m:
        ts = r.positive(m["sample_time"], "plant.sample_time")
    elif time == "continuous":
        r.fail("plant", "time: continuous needs 'sample_time' (the zero-order-hold "
                        "step [s])")
    else:
        ts = float(_keys.lookup("plant.sample_time").default)
    if "states" in m:
        v = m["states"]
        if not isinstance(v, list):
            r.fail("plant.states", f"must be a list of {n} state names, got "
                                   f"{describe(v)}")
        if len(v) != n:
            r.fail("plant.states", f"must name all {n} states (A is {n} x {n}), got "
                                   f"{len(v)}")
        states: list[str] = []
        for i, x in enumerate(v):
            x = r.name(x, f"plant.states[{i}]", "state")
            if x in states:
                r.fail(f"plant.states[{i}]", f"duplicate state name '{x}'")
            states.append(x)
    else:
        states = [f"x{i + 1}" for i in range(n)]
    units: list[str] = []
    if "units" in m:
        v = m["units"]
        if not isinstance(v, list) or len(v) != n:
            r.fail("plant.units", f"must be a list of {n} units (one per state), got "
                                  f"{describe(v)}")
        for i, u in enumerate(v):
            if not isinstance(u, str) or not u.strip() or "\n" in u or len(u) > 20:
                r.fail(f"plant.units[{i}]", f"must be a unit such as m or m/s (a short "
                                            f"string), got {describe(u)}")
            units.append(u.strip())
    return PlantConfig(a=_matrix_tuple(a), b=_matrix_tuple(b), time=time, sample_time=ts,
                       states=tuple(states), units=tuple(units))


def measured(r: Reader, value: Any, states: tuple[str, ...] = STATE_NAMES) -> tuple[str, ...]:
    """Key ``measured``: the states gps and camera both read (their common C)."""
    if value is None:
        return tuple(states)
    return r.state_list(value, "measured", states)


def sensors(r: Reader, value: Any, states: tuple[str, ...]) -> tuple[SensorConfig, ...]:
    """Key ``sensors``: the list of sensors, in file order; the second selectable one is
    S2, whose wait is the ``wait`` axis."""
    path = "sensors"
    if not isinstance(value, list):
        r.fail(path, "must be a list of sensors (mappings with name, measured, noise), "
                     f"got {describe(value)}")
    out: list[SensorConfig] = []
    for i, item in enumerate(value):
        sp = f"{path}[{i}]"
        m = r.mapping(item, sp)
        name = r.name(m["name"], f"{sp}.name", "sensor")
        for k, other in enumerate(out):
            if other.name == name:
                r.fail(f"{sp}.name", f"duplicate sensor name '{name}' (also "
                                     f"sensors[{k}])")
        measured = r.state_list(m["measured"], f"{sp}.measured", states)
        b = len(measured)
        noise = r.matrix(m["noise"], f"{sp}.noise", b, True,
                         f" (one row per measured state, {b})")
        jam = r.enum(m["jam"], f"{sp}.jam") if "jam" in m else "none"
        always_on = r.boolean(m["always_on"], f"{sp}.always_on") \
            if "always_on" in m else False
        wait = 0
        if "wait" in m:
            if always_on:
                r.fail(f"{sp}.wait", "an always_on sensor measures at every step; "
                                     "wait does not apply to it")
            wait = r.integer(m["wait"], f"{sp}.wait", 0, MAX_WAIT)
        out.append(SensorConfig(name=name, measured=measured, noise=noise, jam=jam,
                                always_on=always_on, wait=wait))
    selectable = [i for i, s in enumerate(out) if not s.always_on]
    if not MIN_SELECTABLE <= len(selectable) <= MAX_SELECTABLE:
        want = (f"exactly {MIN_SELECTABLE}" if MIN_SELECTABLE == MAX_SELECTABLE
                else f"{MIN_SELECTABLE} to {MAX_SELECTABLE}")
        r.fail(path, f"needs {want} selectable sensors (not always_on), the S1 and S2 "
                     f"of p and q, got {len(selectable)}"
               + (f" ({', '.join(out[i].name for i in selectable)})" if selectable
                  else ""))
    s2 = selectable[1]
    if isinstance(value[s2], dict) and "wait" in value[s2]:
        r.fail(f"{path}[{s2}].wait", f"sensor '{out[s2].name}' is S2, whose wait is the "
                                    "scenario's `wait` axis (the top-level key wait, "
                                    "the paper's D): give it there, not here")
    return tuple(out)


def attack(r: Reader, value: Any, jams: dict[str, str]) -> AttackConfig | None:
    """``jams``: sensor name -> jam kind. None when the key is absent."""
    m = {} if value is None else r.mapping(value, "attack")
    model = r.enum(m["model"], "attack.model") if "model" in m else "bernoulli"
    correlation = inflation = None
    if "correlation" in m:
        if model != "bursty":
            r.fail("attack.correlation", "applies only to model: bursty (bernoulli "
                                         "jamming has no memory)")
        correlation = r.number(m["correlation"], "attack.correlation")
        if not 0 <= correlation < 1:
            r.fail("attack.correlation", f"must be in [0, 1), got {fmt(correlation)}")
    elif model == "bursty":
        r.fail("attack", "model: bursty needs 'correlation' (c in [0, 1): "
                         "P(jammed next | jammed) = alpha + c (1 - alpha))")
    noisy = [name for name, jam in jams.items() if jam == "noise"]
    if "inflation" in m:
        inflation = r.number(m["inflation"], "attack.inflation")
        if inflation <= 1:
            r.fail("attack.inflation", f"must be > 1, got {fmt(inflation)}")
        if not noisy:
            r.fail("attack.inflation", "applies only to a sensor with jam: noise, and "
                                       "no sensor has it")
    elif noisy:
        where = "attack" if value is not None else "sensors"
        r.fail(where, f"sensor '{noisy[0]}' has jam: noise, which needs "
                      "attack.inflation (> 1, its covariance factor while jammed)")
    if value is None or (m and set(m) <= {"strategic"}):  # the strategic jammer alone
        return None
    return AttackConfig(model=model, correlation=correlation, inflation=inflation)


def strategic(r: Reader, value: Any) -> StrategicConfig | None:
    """Key ``attack.strategic`` (None when absent)."""
    if value is None:
        return None
    key = "attack.strategic"
    m = r.mapping(value, key)
    family = r.enum(m["family"], f"{key}.family") if "family" in m else "bernoulli"
    cost = r.nonnegative(m["cost"], f"{key}.cost") if "cost" in m else None
    budget = budget_axis(r, m["budget"], f"{key}.budget") if "budget" in m else (1.0,)
    correlation = None
    if "correlation" in m:
        if family != "bursty":
            r.fail(f"{key}.correlation", "applies only to family: bursty (bernoulli "
                                         "jamming has no memory)")
        correlation = r.vector(m["correlation"], f"{key}.correlation", 2, "any")
        low, high = correlation
        if not 0 <= low <= high < 1:
            r.fail(f"{key}.correlation", f"must be [low, high] with 0 <= low <= high < 1, "
                                         f"got [{fmt(low)}, {fmt(high)}]")
    elif family == "bursty":
        r.fail(key, "family: bursty needs 'correlation' ([low, high] within [0, 1))")
    if "budget" not in m and cost is None:
        r.fail(key, "needs 'budget' (the largest share of steps it may jam, in [0, 1]) "
                    "or 'cost' (the price of one jammed step)")
    return StrategicConfig(budget=budget, family=family, correlation=correlation, cost=cost)


def budget_axis(r: Reader, value: Any, path: str) -> tuple[float, ...]:
    """A budget (one number in [0, 1]), an increasing list or a range of them."""
    return r.axis(value, path)


def physics(r: Reader, source: "ModelConfig | PlantConfig",
            rows: tuple[tuple[str, ...], ...], path: str) -> None:
    """The discretised model must be finite and (A, every sensor's rows) observable."""
    status, detail = _model_checks(source, rows)
    if status in ("model", "plant"):
        r.fail(status, detail)
    if status == "measured":
        r.fail(path, detail)
    if detail:  # the unobservable states
        what = "(A, C)" if path == "measured" else "(A, the rows of every sensor)"
        r.fail(path, f"{what} is unobservable in {', '.join(detail)}: "
                     "J would be infinite for every policy")


def exclusions(r: Reader, top: dict[str, Any]) -> None:
    """Refuse two keys of :data:`keys.EXCLUSIVE` given together."""
    def present(dotted: str) -> bool:
        node: Any = top
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return False
            node = node[part]
        return True

    for key, other, why in _keys.EXCLUSIVE:
        if present(key) and present(other):
            r.fail(other, f"cannot be used together with '{key}' ({why})")


def simulation(r: Reader, value: Any, plant: Plant, quadrotor: bool) -> SimulationConfig:
    """Key ``simulation``: the circle, LQR weights, runs, seed, the simulated plant, alpha
    and D, and the defences; the sizes follow ``plant`` (the resolved eq.-1 plant)."""
    d = SimulationConfig()
    n, m_in, sample_time = plant.n_states, plant.b.shape[1], plant.sample_time
    s = {} if value is None else r.mapping(value, "simulation")
    ref = {}
    if s.get("reference") is not None:
        ref = r.mapping(s["reference"], "simulation.reference")
    states: tuple[str, ...] = d.states if quadrotor else ()
    if "states" in ref:
        path = "simulation.reference.states"
        v = ref["states"]
        if not isinstance(v, list) or not 2 <= len(v) <= 3:
            r.fail(path, f"must be a list of 2 or 3 state names (the plane or space of "
                         f"the circle), got {describe(v)}")
        states = r.state_list(v, path, plant.states, what="reference state")
    if "center" in ref:
        v = ref["center"]
        k = len(states) if states else (len(v) if isinstance(v, list)
                                        and len(v) in (2, 3) else 3)
        center = r.vector(v, "simulation.reference.center", k, "any")
    else:
        k = len(states) if states else 3
        center = d.center[:k] if quadrotor else (0.0,) * k
    radius = r.positive(ref["radius"], "simulation.reference.radius") \
        if "radius" in ref else d.radius
    period = r.positive(ref["period"], "simulation.reference.period") \
        if "period" in ref else d.period
    duration = d.duration
    if "duration" in s:
        duration = r.positive(s["duration"], "simulation.duration")
    if duration < sample_time:
        key = "model.sample_time" if quadrotor else "plant.sample_time"
        r.fail("simulation.duration", f"must be at least {key} "
                                      f"({fmt(sample_time)} s), got {fmt(duration)}")
    settle = d.settle
    if "settle" in s:
        settle = r.nonnegative(s["settle"], "simulation.settle")
        if settle >= duration:
            r.fail("simulation.settle", f"must be below simulation.duration "
                                        f"({fmt(duration)} s), got {fmt(settle)}")
    qw, rw = identity(n), identity(m_in)
    if s.get("weights") is not None:
        w = r.mapping(s["weights"], "simulation.weights")
        if "state" in w:
            qw = r.matrix(w["state"], "simulation.weights.state", n, True,
                          f" (Q, one row per state, {n})")
        if "input" in w:
            rw = r.matrix(w["input"], "simulation.weights.input", m_in, True,
                          f" (R, one row per input, {m_in})")
    flown = options(r, s, d, quadrotor, states)
    initial = _initial(r, s["initial"], n) if "initial" in s else d.initial
    return SimulationConfig(center=center, radius=radius, period=period, duration=duration,
                            settle=settle, state_weight=qw, input_weight=rw, states=states, initial=initial,
                            **flown, **defences(r, s, duration))


def options(r: Reader, given: dict[str, Any], base: SimulationConfig, quadrotor: bool,
            states: tuple[str, ...]) -> dict[str, Any]:
    """The keys of ``simulation`` that simulate's options also set (:data:`OPTIONS`): each
    one in ``given`` (a raw value, as in a file) checked at its key, the others kept from
    ``base``; then the flight as a whole: the nonlinear plant is the quadrotor's, a
    controller or estimator that linearises the rigid body needs it, and ``trajectory``
    a circle in x, y, z (``states``). Returns the SimulationConfig fields."""
    d = SimulationConfig()
    runs = r.integer(given["runs"], "simulation.runs", 1) if "runs" in given \
        else base.runs
    seed = r.integer(given["seed"], "simulation.seed", 0) if "seed" in given \
        else base.seed
    sim_plant = r.enum(given["plant"], "simulation.plant") if "plant" in given \
        else base.plant
    if sim_plant == "nonlinear" and not quadrotor:
        r.fail("simulation.plant", "nonlinear simulates the quadrotor's rigid body "
                                   "(eqs. 25-26); this scenario has a `plant`: use linear")
    controller = r.enum(given["controller"], "simulation.controller") \
        if "controller" in given else base.controller
    estimator = r.enum(given["estimator"], "simulation.estimator") \
        if "estimator" in given else base.estimator
    for key, value, default in (("controller", controller, d.controller),
                                ("estimator", estimator, d.estimator)):
        if value != default and sim_plant != "nonlinear":
            r.fail(f"simulation.{key}", f"{value} linearises the quadrotor's rigid body "
                                        "(eqs. 25-26) and needs the nonlinear plant (set "
                                        f"{r.named('simulation.plant')} to nonlinear; a "
                                        "linear plant gains nothing from it)")
    if controller == "trajectory" and not set(states) <= {"x", "y", "z"}:
        r.fail("simulation.controller", "trajectory flies the flatness nominal of a circle "
                                        f"of positions x, y, z; the reference states are "
                                        f"{', '.join(states)}")
    alpha = base.alpha
    if "alpha" in given:
        alpha = r.probability(given["alpha"], "simulation.alpha")
    wait = r.integer(given["wait"], "simulation.wait", 0, MAX_WAIT) if "wait" in given \
        else base.wait
    return {"runs": runs, "seed": seed, "plant": sim_plant, "controller": controller,
            "estimator": estimator, "alpha": alpha, "wait": wait}


def _initial(r: Reader, value: Any, n: int) -> "str | tuple[float, ...]":
    """Key ``simulation.initial``: origin, reference or the n numbers of the mean start."""
    key = "simulation.initial"
    if isinstance(value, str) and value in _keys.INITIAL_STARTS:
        return value
    if isinstance(value, list):
        return tuple(r.vector(value, key, n, "any"))
    r.fail(key, f"must be {' or '.join(_keys.INITIAL_STARTS)} or a list of {n} numbers "
                f"(the mean initial state), got {describe(value)}")


def defences(r: Reader, s: dict[str, Any], duration: float) -> dict[str, Any]:
    """simulation.attack_schedule, simulation.adaptive.{window, probe} and
    simulation.robust -> SimulationConfig fields."""
    d = SimulationConfig()
    out: dict[str, Any] = {}
    if s.get("attack_schedule") is not None:
        key = "simulation.attack_schedule"
        value = s["attack_schedule"]
        if not isinstance(value, list) or not value:
            r.fail(key, "must be a non-empty list of {from: SECONDS, alpha: A}, got "
                        f"{describe(value)}")
        segs = []
        for i, seg in enumerate(value):
            m = r.mapping(seg, f"{key}[{i}]", ("from", "alpha"))
            for k in ("from", "alpha"):
                if k not in m:
                    r.fail(f"{key}[{i}]", f"missing required key '{k}'")
            t = r.nonnegative(m["from"], f"{key}[{i}].from")
            a = r.number(m["alpha"], f"{key}[{i}].alpha")
            if not 0.0 <= a <= 1.0:
                r.fail(f"{key}[{i}].alpha", f"must be in [0, 1], got {fmt(a)}")
            if i == 0 and t != 0.0:
                r.fail(f"{key}[0].from", f"the schedule must start at 0 s, got {fmt(t)}")
            if i > 0 and t <= segs[-1][0]:
                r.fail(f"{key}[{i}].from", f"must be after the previous segment's "
                                           f"{fmt(segs[-1][0])} s, got {fmt(t)}")
            if t >= duration:
                r.fail(f"{key}[{i}].from", f"{fmt(t)} s is not before the end of the "
                                           f"flight (simulation.duration = {fmt(duration)} s)")
            segs.append((t, a))
        out["attack_schedule"] = tuple(segs)
    if s.get("adaptive") is not None:
        m = r.mapping(s["adaptive"], "simulation.adaptive", ("window", "probe"))
        out["adaptive_window"] = (r.integer(m["window"], "simulation.adaptive.window", 1,
                                            1_000_000) if "window" in m
                                  else d.adaptive_window)
        if "probe" in m:
            probe = r.number(m["probe"], "simulation.adaptive.probe")
            if not 0.0 <= probe < 1.0:
                r.fail("simulation.adaptive.probe", f"must be in [0, 1), got {fmt(probe)}")
            out["adaptive_probe"] = probe
    if s.get("robust") is not None:
        key = "simulation.robust"
        value = s["robust"]
        if not isinstance(value, list) or len(value) != 2:
            r.fail(key, f"must be a list [LOW, HIGH], got {describe(value)}")
        low, high = (r.number(v, f"{key}[{i}]") for i, v in enumerate(value))
        if not 0.0 <= low <= high <= 1.0:
            r.fail(key, f"need 0 <= LOW <= HIGH <= 1, got [{fmt(low)}, {fmt(high)}]")
        out["robust"] = (low, high)
    return out


def scenario(r: Reader, data: Any) -> Scenario:
    """The whole file (the top-level mapping) -> a validated Scenario."""
    if data is None:
        r.fail("", "the config is empty (expected a mapping with at least 'name')")
    top = r.mapping(data, "")
    name = top["name"]
    if not isinstance(name, str) or not name.strip():
        r.fail("name", f"must be a non-empty string, got {describe(name)}")
    if len(name) > 200 or any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        r.fail("name", "must be a single line of at most 200 characters")
    exclusions(r, top)

    pc = plant(r, top["plant"]) if "plant" in top else model(r, top.get("model"))
    states = tuple(pc.states)
    n = len(states)
    if "sensors" in top:
        listed = sensors(r, top["sensors"], states)
        physics(r, pc, tuple(s.measured for s in listed), "sensors")
        jams = {s.name: s.jam for s in listed}
    else:
        measured_states = measured(r, top.get("measured"), states)
        physics(r, pc, (measured_states,), "measured")
        jams = dict(PAPER_SENSORS)
    ac = attack(r, top.get("attack"), jams)
    raw_attack = top.get("attack")
    jammer = strategic(r, raw_attack.get("strategic")) if isinstance(raw_attack, dict) else None

    noise = {}
    if top.get("noise") is not None:
        noise = r.mapping(top["noise"], "noise")
    note_n = f" (one row per state, {n})"
    process = r.matrix(noise.get("process", 1.0), "noise.process", n, True, note_n)
    if "sensors" not in top:
        b = len(measured_states)
        note_b = f" (one row per measured state, {b})"
        listed = paper_sensors(
            measured_states,
            r.matrix(noise.get("gps", 1.0), "noise.gps", b, True, note_b),
            r.matrix(noise.get("camera", 4.0), "noise.camera", b, True, note_b))
    initial = r.matrix(noise.get("initial", 1.0), "noise.initial", n, False, note_n)

    wait = r.waits(top["wait"], "wait") if "wait" in top else (0, 1, 2)
    alpha = r.axis(top["alpha"], "alpha") if "alpha" in top else _paper_range()
    p = q = _paper_range()
    if top.get("grid") is not None:
        g = r.mapping(top["grid"], "grid")
        if "p" in g:
            p = r.axis(g["p"], "grid.p")
        if "q" in g:
            q = r.axis(g["q"], "grid.q")
    nbytes = len(wait) * len(alpha) * len(p) * len(q) * 8
    if nbytes > MAX_GRID_BYTES:
        r.fail("grid", f"the sweep is too large for memory: {len(wait)} x {len(alpha)} "
                       f"x {len(p)} x {len(q)} (D x alpha x p x q) points need "
                       f"{nbytes / 2**30:.1f} GiB, more than "
                       f"{MAX_GRID_BYTES / 2**30:.0f} GiB")

    tol, max_iter = 1e-9, 100_000
    if top.get("solver") is not None:
        sv = r.mapping(top["solver"], "solver")
        if "tol" in sv:
            tol = r.number(sv["tol"], "solver.tol")
            if not 0 < tol <= 1e-3:
                r.fail("solver.tol", f"must be in (0, 1e-3], got {fmt(tol)}")
        if "max_iter" in sv:
            max_iter = r.integer(sv["max_iter"], "solver.max_iter", 1)

    study = _study.study_section(r, top.get("study"), tuple(s.name for s in listed)
                                 if "sensors" in top else None)
    written = frozenset(k for k, given in (("sensors", "sensors" in top),
                                           ("attack", ac is not None)) if given)
    scenario = Scenario(name=name, plant_config=pc, sensors=listed, process=process,
                        initial=initial, wait=wait, alpha=alpha, p=p, q=q, tol=tol,
                        max_iter=max_iter, attack=ac or AttackConfig(), written=written,
                        study=study, strategic=jammer)
    sim = simulation(r, top.get("simulation"), scenario.plant(), scenario.is_quadrotor)
    raw = top.get("simulation") or {}
    if raw.get("spoof") is not None or raw.get("detector") is not None:
        built = scenario.sensor_list()
        sim = dataclasses.replace(
            sim, spoof=_integrity.spoof(r, raw.get("spoof"), built, states, sim.duration),
            detector=_integrity.detector(r, raw.get("detector"), built))
        _integrity.check_stealthy(r, sim.spoof, sim.detector, built, sim.plant, sim.estimator)
    return dataclasses.replace(scenario, simulation=sim)
