"""The scenario file's keys: one declarative table for the parser and the JSON Schema.

:data:`SPEC` is the tree of every key of a scenario file: its kind (what values it takes),
allowed values, default and a one-line description. :mod:`reader` and :mod:`sections`
read it for the keys a mapping may have, the required keys, the allowed values of the
enumerations and the mutually exclusive keys (:data:`EXCLUSIVE`); :func:`json_schema`
turns the same table into a JSON Schema (draft 2020-12) for editors (``securetrack
schema``). The semantic checks that a schema cannot express (positive definiteness,
observability, matrix sizes that depend on other keys) are in :mod:`reader` and
:mod:`sections`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..model.quadrotor import STATE_NAMES
from ..model.system import ATTACK_MODELS, CONTROLLERS, ESTIMATORS, JAM_KINDS, PLANTS

TIMES = ("discrete", "continuous")
#: Where simulate starts the vehicle (``simulation.initial``), besides a list of numbers.
INITIAL_STARTS = ("origin", "reference")
#: The spoofer's kinds (simulation.spoof.kind), the detectors and their reactions.
SPOOF_KINDS = ("bias", "ramp", "replay", "flip", "stealthy")
DETECTOR_TYPES = ("none", "chi2", "cusum")
ON_ALARM = ("none", "reject", "switch")
#: Largest camera wait D (the Markov chain has D + 3 modes).
MAX_WAIT = 1000
#: Regular expression for sensor and state names.
NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,39}$"


@dataclass(frozen=True)
class Key:
    """One key of the scenario file.

    ``kind``: section (a mapping of ``children``), list (a list of ``item``), number,
    integer, string, boolean, enum (one of ``enum``), name (a sensor or state name),
    matrix (s, a diagonal list or the full matrix), array (a full matrix, list of rows),
    vector (``size`` numbers), axis (alpha/p/q), waits, study (parameter paths to values), states (``all``, a name or a list
    of names), initial (one of ``enum`` or a list of numbers). ``minimum``/``exclusive_minimum``/``maximum``/``exclusive_maximum`` bound
    numbers; ``default`` is the value used when the key is absent (None: no default or one
    that depends on other keys, described in ``default_doc``).
    """

    kind: str
    doc: str
    default: Any = None
    enum: tuple = ()
    children: dict[str, "Key"] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    item: "Key | None" = None
    size: int | None = None
    minimum: float | None = None
    exclusive_minimum: float | None = None
    maximum: float | None = None
    exclusive_maximum: float | None = None
    min_items: int | None = None
    max_items: int | None = None
    nullable: bool = False

    @property
    def allowed(self) -> tuple[str, ...]:
        return tuple(self.children)


def _section(doc: str, required: tuple[str, ...] = (), **children: Key) -> Key:
    return Key("section", doc, children=dict(children), required=required)


_AXIS = "a range {start, stop, step} (stop inclusive), a list or one number, all in [0, 1]"
_MATRIX = "a number s (s I), a list (diagonal) or a list of lists (the matrix)"

SPEC: Key = _section(
    "A securetrack scenario file (paper: Katewa et al., secure sensor selection).",
    required=("name",),
    name=Key("string", "Scenario name (non-empty, one line, at most 200 characters)."),
    model=_section(
        "Quadrotor physical parameters (Section V-A); excludes `plant`.",
        mass=Key("number", "Quadrotor mass m [kg].", 0.468, exclusive_minimum=0),
        gravity=Key("number", "Gravitational acceleration g [m/s^2].", 9.81,
                    exclusive_minimum=0),
        drag=Key("vector", "Translational drag Dx, Dy, Dz [kg/s].", [1.0, 1.0, 1.0], size=3,
                 minimum=0),
        inertia=Key("vector", "Moments of inertia Ixx, Iyy, Izz [kg m^2].",
                    [4.85e-3, 4.85e-3, 8.801e-3], size=3, exclusive_minimum=0),
        sample_time=Key("number", "Ts of the zero-order-hold discretisation (eq. 1) [s].", 0.1,
                        exclusive_minimum=0),
    ),
    plant=_section(
        "A linear plant x+ = A x + B u + w instead of the quadrotor; excludes `model`.",
        required=("A", "B"),
        A=Key("array", "State matrix A (n x n): discrete, or continuous Ac with time: "
                       "continuous."),
        B=Key("array", "Input matrix B (n x m), discrete or continuous as A."),
        time=Key("enum", "discrete: x+ = A x + B u + w; continuous: dx/dt = A x + B u, "
                         "zero-order hold with sample_time.", "discrete", enum=TIMES),
        sample_time=Key("number", "Step of the discrete model (and simulate's time axis) [s]; "
                                  "required for time: continuous.", 1.0, exclusive_minimum=0),
        states=Key("list", "State names for `measured` (default x1 .. xn).",
                   item=Key("name", "A state name."), min_items=1),
        units=Key("list", "The unit of each state, in the order of `states` (e.g. m, m/s), "
                          "shown on the figures' axes (default none shown).",
                  item=Key("string", "A unit."), min_items=1),
    ),
    measured=Key("states", "States seen by both paper sensors (gps, camera): the rows of C "
                           "(eqs. 2-3); excludes `sensors`.", "all"),
    sensors=Key(
        "list", "The sensors (instead of gps and camera from measured / noise.gps / "
                "noise.camera); the selectable ones (not always_on), in order, are S1, S2.",
        min_items=2,
        item=_section(
            "One sensor: y = C x + v, v ~ N(0, noise).",
            required=("name", "measured", "noise"),
            name=Key("name", "Sensor name (unique)."),
            measured=Key("states", "State names it measures (the rows of its C), or all."),
            noise=Key("matrix", "Measurement noise covariance (rows x rows, SPD): " + _MATRIX
                      + "."),
            jam=Key("enum", "What the jammer does to it: none, loss (no measurement) or noise "
                            "(covariance times attack.inflation).", "none", enum=JAM_KINDS),
            always_on=Key("boolean", "Measures at every step; never chosen by the policy.",
                          False),
            wait=Key("integer", "Fixed computation wait of S1 (and further selectable sensors) "
                                "[samples]; S2's wait is the top-level `wait` axis.", 0,
                     minimum=0, maximum=MAX_WAIT),
        ),
    ),
    attack=_section(
        "The one jammer behind every sensor whose jam is not none.",
        model=Key("enum", "bernoulli: jammed i.i.d. with probability alpha (the paper); "
                          "bursty: a two-state Markov chain with stationary rate alpha.",
                  "bernoulli", enum=ATTACK_MODELS),
        correlation=Key("number", "bursty only (required there): c in [0, 1); "
                                  "P(jammed | jammed) = alpha + c (1 - alpha).",
                        minimum=0, exclusive_maximum=1),
        inflation=Key("number", "Covariance factor (> 1) of a jam: noise sensor while jammed; "
                                "required exactly when a sensor has jam: noise.",
                      exclusive_minimum=1),
        strategic=_section(
            "The strategic jammer of `securetrack game`: it chooses its law within a budget "
            "to hurt the most (it does not change the attacker of the other commands).",
            budget=Key("axis", "The largest average share of steps it may jam, in [0, 1]: "
                               "one number, a list or a range {start, stop, step} (a budget "
                               "sweep); required unless `cost` is given (then 1).",
                       minimum=0, maximum=1),
            family=Key("enum", "bernoulli: a rate alpha <= budget, jammed i.i.d.; bursty: "
                               "the bursty law (attack.model bursty) with stationary rate "
                               "alpha <= budget and a correlation in `correlation`.",
                       "bernoulli", enum=ATTACK_MODELS),
            correlation=Key("vector", "bursty only (required there): [low, high] within "
                                      "[0, 1), the burst correlations it may choose.",
                            size=2, minimum=0, exclusive_maximum=1),
            cost=Key("number", "The price of one jammed step, in J's units: the jammer "
                               "maximises J - cost alpha (within the budget, if given).",
                     minimum=0),
        ),
    ),
    noise=_section(
        "Covariances: " + _MATRIX + ".",
        process=Key("matrix", "Process noise covariance W (n x n, SPD).", 1.0),
        gps=Key("matrix", "GPS noise covariance V1 (b x b, SPD); excludes `sensors`.", 1.0),
        camera=Key("matrix", "Camera noise covariance V2 (b x b, SPD); excludes `sensors`.",
                   4.0),
        initial=Key("matrix", "Initial state covariance X0 (n x n, PSD).", 1.0),
    ),
    wait=Key("waits", "S2's (the camera's) computation waits D to sweep [samples].", [0, 1, 2]),
    alpha=Key("axis", "Attack (jamming) probabilities alpha to sweep: " + _AXIS + ".",
              {"start": 0.0, "stop": 1.0, "step": 0.01}),
    grid=_section(
        "The policy grid searched for the optimum (eq. 24).",
        p=Key("axis", "p = P(S1 -> S2): " + _AXIS + ".", {"start": 0.0, "stop": 1.0,
                                                           "step": 0.01}),
        q=Key("axis", "q = P(S2 -> S1): " + _AXIS + ".", {"start": 0.0, "stop": 1.0,
                                                           "step": 0.01}),
    ),
    solver=_section(
        "Fixed point of eq. (22).",
        tol=Key("number", "Relative convergence tolerance, in (0, 1e-3].", 1e-9,
                exclusive_minimum=0, maximum=1e-3),
        max_iter=Key("integer", "Value-iteration cap.", 100_000, minimum=1),
    ),
    study=Key("study", "A design study (securetrack study): a mapping from a parameter's dotted "
                       "key path (noise.gps, sensors.NAME.noise, model.sample_time, "
                       "attack.correlation, a simulation key) to its values: a list, "
                       "{start, stop, step}, {start, stop, num, scale: log}, or {scale: "
                       "VALUES}, factors of the scenario's own value (a noise matrix); the "
                       "study points are the product of the parameters."),
    simulation=_section(
        "Closed-loop Monte Carlo (Section V-B).",
        reference=_section(
            "Circular reference trajectory.",
            center=Key("vector", "Centre of the circle, one number per reference state [m].",
                       [0.0, 0.0, 30.0]),
            radius=Key("number", "Radius [m].", 30.0, exclusive_minimum=0),
            period=Key("number", "Time per lap [s].", 60.0, exclusive_minimum=0),
            states=Key("list", "The 2 or 3 states that track the circle (default x, y, z for "
                               "the quadrotor; required for a plant).",
                       item=Key("name", "A state name."), min_items=2, max_items=3),
        ),
        duration=Key("number", "Simulated time per run [s].", 60.0, exclusive_minimum=0),
        settle=Key("number", "Start of the steady window [s]: the steady mean of tr(Pi_k), "
                             "the RMS error after the transient and the steady part of the "
                             "figures are over t >= settle (before simulation.duration).",
                   10.0, minimum=0),
        initial=Key("initial", "The mean initial state of every run (its spread is "
                               "noise.initial; the filter starts from it): origin (all "
                               "states 0), reference (on the circle's first point, with its "
                               "velocity) or a list of n numbers.", "origin",
                    enum=INITIAL_STARTS),
        weights=_section(
            "LQR weights: " + _MATRIX + ".",
            state=Key("matrix", "State weight Q (n x n, SPD).", 1.0),
            input=Key("matrix", "Input weight R (m x m, SPD).", 1.0),
        ),
        runs=Key("integer", "Monte Carlo runs.", 100, minimum=1),
        seed=Key("integer", "Random seed.", 2017, minimum=0),
        plant=Key("enum", "linear, or nonlinear (the quadrotor only, eqs. 25-26).", "linear",
                  enum=PLANTS),
        controller=Key("enum", "hover (the hover LQR of Lemma 4.2), or trajectory (the "
                               "time-varying LQR along the flatness nominal; plant nonlinear "
                               "only); --controller overrides it.", "hover", enum=CONTROLLERS),
        estimator=Key("enum", "kf (the Kalman filter of eqs. 17-19 on the hover model), or ekf "
                              "(the extended Kalman filter through the rigid body; plant "
                              "nonlinear only); --estimator overrides it.", "kf",
                      enum=ESTIMATORS),
        alpha=Key("number", "Attack probability simulated (the paper's Fig. 3a); --alpha "
                            "overrides it.", 0.2, minimum=0, maximum=1),
        wait=Key("integer", "Camera wait D simulated; --wait overrides it.", 0, minimum=0,
                 maximum=MAX_WAIT),
        attack_schedule=Key(
            "list", "A time-varying attacker: the true jam rate, piecewise constant "
                    "from 0 s; without it the true alpha is simulation.alpha / --alpha.",
            item=_section("One piece of the schedule.", required=("from", "alpha"),
                          **{"from": Key("number", "Start of this piece [s] (the first: 0).",
                                         minimum=0),
                             "alpha": Key("number", "Jam rate from then on.", minimum=0,
                                          maximum=1)}),
            min_items=1),
        adaptive=_section(
            "The adaptive policy (--policy adaptive).",
            window=Key("integer", "GPS attempts the jam-rate estimate looks back on.", 50,
                       minimum=1, maximum=1_000_000),
            probe=Key("number", "Least share of steps spent trying the GPS.", 0.05,
                      minimum=0, exclusive_maximum=1),
        ),
        robust=Key("vector", "[LOW, HIGH]: the alpha interval of --policy robust (the "
                             "minimax-regret policy).", size=2),
        spoof=_section(
            "An integrity attack on one sensor's readings (simulate and detect only; it "
            "does not change the bound).",
            required=("sensor", "kind"),
            sensor=Key("name", "The spoofed sensor (any sensor of the scenario)."),
            kind=Key("enum", "bias: a fixed offset; ramp: an offset growing at `rate`; "
                             "replay: readings recorded from `replay_from` played back; flip: "
                             "the innovation's sign reversed on the corrupted rows; stealthy: the "
                             "innovation shifted at the noncentrality of `level` every step, "
                             "where it grows the deviation most.",
                     enum=SPOOF_KINDS),
            states=Key("list", "The sensor's measured states whose readings are corrupted "
                               "(default: all it measures).",
                       item=Key("name", "A state name."), min_items=1),
            start=Key("number", "Time the spoof starts [s].", 0.0, minimum=0),
            stop=Key("number", "Time the spoof ends [s] (null: the end of the run).",
                     exclusive_minimum=0, nullable=True),
            bias=Key("vector", "bias: the offset added to each corrupted state's reading."),
            rate=Key("vector", "ramp: the offset's growth per second on each corrupted "
                               "state's reading (0 at `start`)."),
            replay_from=Key("number", "replay: the readings recorded from this time [s] "
                                      "(before `start`) are played back from `start` on.",
                            minimum=0),
            level=Key("number", "stealthy: the per-step alarm probability the spoofer "
                                "accepts (above detector.false_alarm); its noncentrality "
                                "is the one at which the chi2 test alarms this often.",
                      exclusive_minimum=0, exclusive_maximum=1),
        ),
        detector=_section(
            "A residual detector on the Kalman filter's innovations, and what an alarm does.",
            type=Key("enum", "none, chi2 (the innovation's normalised square per step) or "
                             "cusum (two-sided CUSUM on each whitened innovation row).",
                     "none", enum=DETECTOR_TYPES),
            sensors=Key("list", "The sensors whose innovations are tested (default: every "
                                "selectable sensor).",
                        item=Key("name", "A sensor name."), min_items=1),
            false_alarm=Key("number", "chi2: the per-test level; threshold "
                                      "chi2.ppf(1 - level, rows measured).", 0.01,
                            exclusive_minimum=0, exclusive_maximum=1),
            drift=Key("number", "cusum: the drift k (in standard deviations of a whitened "
                                "row).", 0.5, minimum=0),
            threshold=Key("number", "cusum: the alarm threshold h.", 5.0, exclusive_minimum=0),
            on_alarm=Key("enum", "none; reject (skip the alarmed rows' update); switch (fly "
                                 "another selectable sensor for `hold` seconds).", "none",
                         enum=ON_ALARM),
            hold=Key("number", "switch: seconds flown on the other selectable sensor after an "
                               "alarm.", 5.0, exclusive_minimum=0),
        ),
    ),
)

#: Pairs of keys (dotted paths) that exclude each other: (key, other, why).
EXCLUSIVE: tuple[tuple[str, str, str], ...] = (
    ("plant", "model", "`model` is the quadrotor's, `plant` replaces it"),
    ("sensors", "measured", "each sensor has its own `measured`"),
    ("sensors", "noise.gps", "each sensor has its own `noise`"),
    ("sensors", "noise.camera", "each sensor has its own `noise`"),
)


def lookup(path: str) -> Key:
    """The Key at a dotted path; list indices (``sensors[1].name``) are skipped."""
    import re

    key = SPEC
    for part in re.sub(r"\[\d+\]", "", path).split("."):
        if not part:
            continue
        if key.kind == "list" and key.item is not None:
            key = key.item
        key = key.children[part]
    if key.kind == "list" and key.item is not None and key.item.kind == "section":
        return key.item
    return key


# --------------------------------------------------------------------------- JSON Schema

_NUM = {"type": "number"}


def _bounds(key: Key, out: dict) -> dict:
    for attr, name in (("minimum", "minimum"), ("exclusive_minimum", "exclusiveMinimum"),
                       ("maximum", "maximum"), ("exclusive_maximum", "exclusiveMaximum")):
        v = getattr(key, attr)
        if v is not None:
            out[name] = v
    return out


def _schema(key: Key) -> dict:
    k = key.kind
    if k == "section":
        out: dict[str, Any] = {"type": "object",
                               "properties": {n: _schema(c) for n, c in key.children.items()},
                               "additionalProperties": False}
        if key.required:
            out["required"] = list(key.required)
    elif k == "list":
        out = {"type": "array", "items": _schema(key.item)}
        if key.item.kind == "name":
            out["uniqueItems"] = True
    elif k == "number":
        out = _bounds(key, dict(_NUM))
    elif k == "integer":
        out = _bounds(key, {"type": "integer"})
    elif k == "string":
        out = {"type": "string", "minLength": 1, "maxLength": 200}
    elif k == "boolean":
        out = {"type": "boolean"}
    elif k == "enum":
        out = {"enum": list(key.enum)}
    elif k == "name":
        out = {"type": "string", "pattern": NAME_PATTERN}
    elif k == "vector":
        out = {"type": "array", "items": _bounds(key, dict(_NUM))}
        if key.size is not None:
            out["minItems"] = out["maxItems"] = key.size
    elif k == "array":
        out = {"type": "array", "minItems": 1,
               "items": {"type": "array", "minItems": 1, "items": _NUM}}
    elif k == "matrix":
        out = {"anyOf": [_NUM, {"type": "array", "minItems": 1, "items": _NUM},
                         {"type": "array", "minItems": 1,
                          "items": {"type": "array", "minItems": 1, "items": _NUM}}]}
    elif k == "axis":
        unit = {"type": "number", "minimum": 0, "maximum": 1}
        out = {"anyOf": [unit, {"type": "array", "minItems": 1, "items": unit},
                         {"type": "object", "additionalProperties": False,
                          "required": ["start", "stop", "step"],
                          "properties": {"start": unit, "stop": unit,
                                         "step": {"type": "number", "exclusiveMinimum": 0}}}]}
    elif k == "waits":
        d = {"type": "integer", "minimum": 0, "maximum": MAX_WAIT}
        out = {"anyOf": [d, {"type": "array", "minItems": 1, "items": d, "uniqueItems": True}]}
    elif k == "initial":
        out = {"anyOf": [{"enum": list(key.enum)},
                         {"type": "array", "minItems": 1, "items": _NUM}]}
    elif k == "study":
        values = {"anyOf": [{"type": "array", "minItems": 1, "items": _NUM},
                            {"type": "object", "additionalProperties": False,
                             "required": ["start", "stop", "step"],
                             "properties": {"start": _NUM, "stop": _NUM, "step": _NUM}},
                            {"type": "object", "additionalProperties": False,
                             "required": ["start", "stop", "num"],
                             "properties": {"start": _NUM, "stop": _NUM,
                                            "num": {"type": "integer", "minimum": 1},
                                            "scale": {"enum": ["linear", "log"]}}}]}
        out = {"type": "object", "minProperties": 1,
               "additionalProperties": {"anyOf": values["anyOf"] + [
                   {"type": "object", "additionalProperties": False, "required": ["scale"],
                    "properties": {"scale": values}}]}}
    elif k == "states":
        name = {"type": "string", "pattern": NAME_PATTERN}
        out = {"anyOf": [{"const": "all"}, name,
                         {"type": "array", "minItems": 1, "uniqueItems": True, "items": name}]}
    else:  # pragma: no cover - a typo in SPEC
        raise ValueError(f"unknown key kind {k!r}")
    if key.min_items is not None:
        out["minItems"] = key.min_items
    if key.max_items is not None:
        out["maxItems"] = key.max_items
    if key.nullable:
        out = {"anyOf": [out, {"type": "null"}]}
    out["description"] = key.doc
    if key.default is not None:
        out["default"] = key.default
    return out


def _present(path: str) -> dict:
    """Schema: the dotted key path is present."""
    parts = path.split(".")
    node: dict = {"required": [parts[-1]]}
    for part in reversed(parts[:-1]):
        node = {"required": [part], "properties": {part: node}}
    return node


def json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a scenario file, from :data:`SPEC`."""
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "title": "securetrack scenario"}
    out.update(_schema(SPEC))
    out["allOf"] = [{"not": {"allOf": [_present(a), _present(b)]}} for a, b, _ in EXCLUSIVE]
    return out


__all__ = ["Key", "SPEC", "EXCLUSIVE", "lookup", "json_schema", "STATE_NAMES"]
