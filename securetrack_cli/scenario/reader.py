"""The reader of a config's values: numbers, matrices, grids, names, each at a key path.

:class:`Reader` knows the kinds of value a scenario file holds, not its sections (those are
in :mod:`sections`): a number, a positive number, an integer in a range, a fixed-length
vector, a covariance or weight matrix (``s`` for s I, a list for a diagonal, a list of rows;
symmetric positive definite or semi-definite), a full matrix, a probability axis (a range,
a list or one number), the wait axis D, an enumeration, a name, a list of state names and
a mapping with the keys of :data:`keys.SPEC`. Every failure raises
:class:`~securetrack_cli.errors.UserError` with one line naming the file, the key path and
what is wrong; the helpers at the end describe a value for such a message without walking
a (possibly huge) container.
"""
from __future__ import annotations

import difflib
import math
import numbers
import re
from typing import Any

import numpy as np

from . import keys as _keys
from ..errors import UserError
from .keys import MAX_WAIT

#: A matrix as the frozen config holds it: a tuple of rows of floats.
Matrix = tuple[tuple[float, ...], ...]

#: Most values one alpha/p/q axis may have (a range is refused before it is built).
MAX_AXIS_VALUES = 1_000_000
#: Largest number of states of a `plant` (the bound works with n x n matrices per mode).
MAX_PLANT_STATES = 200
#: Largest integer accepted for runs, seed, max_iter (numpy int64).
MAX_INT = 2**63 - 1
#: Relative asymmetry tolerated in a covariance/weight matrix (it is then symmetrised).
SYMMETRY_RTOL = 1e-12
#: A positive definite matrix must have lambda_min > PD_RCOND * lambda_max.
PD_RCOND = 1e-12


class Reader:
    """Reads the values of one config: each method checks one kind of value at a key path
    and returns it in plain Python types, or raises UserError naming the file (``source``;
    none if empty) and the key path. ``names`` renames key paths in the messages, for
    values that are a command's options rather than a file's keys (``simulation.alpha``
    -> ``--alpha``). One instance per parse."""

    def __init__(self, source: str, names: dict[str, str] | None = None):
        self.source = source
        self.names = names or {}

    def named(self, path: str) -> str:
        """How messages name the key at ``path`` (its option, where it is one)."""
        return self.names.get(path, path)

    def fail(self, path: str, message: str) -> "None":
        path = self.named(path)
        where = [part for part in (self.source, path) if part]
        raise UserError(one_line(": ".join(where + [message])))

    def probability(self, value: Any, path: str) -> float:
        """A number in [0, 1] (an attack probability alpha)."""
        x = self.number(value, path)
        if not 0 <= x <= 1:
            self.fail(path, f"must be in [0, 1], got {fmt(x)}")
        return x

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
            self.fail(path, f"{lead} (key: value pairs), got {describe(value)}")
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                shown = short(key) if isinstance(key, str) else describe(key)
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
            self.fail(path, f"must be a number, got {describe(value)}{hint}")
        try:
            x = float(value)
        except (OverflowError, ValueError, TypeError):
            self.fail(path, f"must be a finite number, got {describe(value)}")
        if not math.isfinite(x):
            self.fail(path, f"must be a finite number, got {x}")
        return x + 0.0  # -0.0 -> 0.0

    def positive(self, value: Any, path: str) -> float:
        x = self.number(value, path)
        if x <= 0:
            self.fail(path, f"must be > 0, got {fmt(x)}")
        return x

    def nonnegative(self, value: Any, path: str) -> float:
        x = self.number(value, path)
        if x < 0:
            self.fail(path, f"must be >= 0, got {fmt(x)}")
        return x

    def integer(self, value: Any, path: str, minimum: int = 0, maximum: int = MAX_INT) -> int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            self.fail(path, f"must be an integer, got {describe(value)}")
        if isinstance(value, numbers.Integral):
            i = int(value)
        else:
            try:
                x = float(value)
            except (OverflowError, ValueError, TypeError):
                self.fail(path, f"must be an integer, got {describe(value)}")
            if not math.isfinite(x) or x != math.floor(x):
                self.fail(path, f"must be an integer, got {describe(value)}")
            if abs(x) > MAX_INT:
                self.fail(path, f"must be at most {maximum}, got {fmt(x)}")
            i = int(x)
        if i < minimum:
            self.fail(path, f"must be an integer >= {minimum}, got {describe(i)}")
        if i > maximum:
            self.fail(path, f"must be at most {maximum}, got {describe(i)}")
        return i

    def vector(self, value: Any, path: str, n: int, kind: str) -> tuple[float, ...]:
        if not isinstance(value, list):
            self.fail(path, f"must be a list of {n} numbers, got {describe(value)}")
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
                                                  f"{describe(row)}")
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
                            f"lists (the matrix), got {describe(value)}")
        with np.errstate(all="ignore"):
            scale = float(np.max(np.abs(m)))
            asym = np.abs(m - m.T)
            if float(np.max(asym)) > SYMMETRY_RTOL * scale:
                i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
                self.fail(path, f"must be symmetric {what} (not symmetric: "
                                f"[{i}][{j}] = {fmt(m[i, j])} but [{j}][{i}] = {fmt(m[j, i])})")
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
                self.fail(path, f"must be symmetric positive definite (min eigenvalue {fmt(lo)})")
            if lo <= PD_RCOND * hi:
                self.fail(path, "must be symmetric positive definite (numerically singular: "
                                f"min eigenvalue {fmt(lo)}, max {fmt(hi)})")
        elif lo < -PD_RCOND * hi:
            self.fail(path, f"must be symmetric positive semi-definite (min eigenvalue {fmt(lo)})")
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
                self.fail(f"{path}.step", f"must be > 0, got {fmt(step)}")
            if start < 0 or start > 1:
                self.fail(f"{path}.start", f"must be in [0, 1], got {fmt(start)}")
            if stop < 0 or stop > 1:
                self.fail(f"{path}.stop", f"must be in [0, 1], got {fmt(stop)}")
            if stop < start:
                self.fail(path, f"the range is empty (stop {fmt(stop)} < start {fmt(start)})")
            with np.errstate(all="ignore"):
                span = (stop - start) / step + 1e-9
            if not math.isfinite(span) or span + 1 > MAX_AXIS_VALUES:
                self.fail(path, f"the range has more than {MAX_AXIS_VALUES} values "
                                f"(step {fmt(step)} is too small)")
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
                    self.fail(f"{path}[{i}]", f"must be in [0, 1], got {fmt(x)}")
                if values and x <= values[-1]:
                    self.fail(f"{path}[{i}]", "values must be strictly increasing, without "
                                              f"duplicates ({fmt(x)} follows {fmt(values[-1])})")
                values.append(x)
            return tuple(values)
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            x = self.number(value, path)
            if x < 0 or x > 1:
                self.fail(path, f"must be in [0, 1], got {fmt(x)}")
            return (x,)
        self.fail(path, "must be a range {start, stop, step}, a list of numbers or a number, "
                        f"got {describe(value)}")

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
                self.fail(sub, f"D must be a non-negative integer, got {describe(v)}")
            if isinstance(v, numbers.Integral):
                d = int(v)
            else:
                x = float(v)
                if not math.isfinite(x) or x != math.floor(x):
                    self.fail(sub, f"D must be a non-negative integer, got {describe(v)}")
                d = int(x)
            if d < 0:
                self.fail(sub, f"D must be a non-negative integer, got {describe(d)}")
            if d > MAX_WAIT:
                self.fail(sub, f"D = {describe(d)} is too large (at most {MAX_WAIT})")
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
        self.fail(path, f"must be {what}, got {describe(value)}{hint}")

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, (bool, np.bool_)):
            self.fail(path, f"must be true or false, got {describe(value)}")
        return bool(value)

    def name(self, value: Any, path: str, what: str) -> str:
        """A sensor or state name: a letter, then letters, digits or _ (at most 40)."""
        if not isinstance(value, str) or not re.match(_keys.NAME_PATTERN, value):
            self.fail(path, f"must be a {what} name (a letter, then letters, digits or _, at "
                            f"most 40 characters), got {describe(value)}")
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
            self.fail(path, f"must be 'all' or a list of state names, got {describe(value)}")
        if not names:
            self.fail(path, "must name at least one state (or be 'all')")
        seen: list[str] = []
        for i, s in enumerate(names):
            sub = path if isinstance(value, str) else f"{path}[{i}]"
            if not isinstance(s, str):
                self.fail(sub, f"must be a state name, got {describe(s)}")
            if s not in states:
                close = difflib.get_close_matches(s, states, n=1, cutoff=0.6)
                listed = ", ".join(states[:20]) + (", ..." if len(states) > 20 else "")
                valid = f"all, {listed}" if what == "measured state" else listed
                hint = f" (did you mean '{close[0]}'?)" if close else f" (valid: {valid})"
                self.fail(sub, f"unknown state {short(s)}{hint}")
            if s in seen:
                self.fail(sub, f"duplicate {what} '{s}'")
            seen.append(s)
        return tuple(seen)

    def array(self, value: Any, path: str) -> np.ndarray:
        """A full matrix as a list of rows of finite numbers, shape (r, c), r, c >= 1."""
        if not isinstance(value, list) or not value or \
                not all(isinstance(row, list) for row in value):
            self.fail(path, f"must be a matrix: a list of rows (lists of numbers), e.g. "
                            f"[[1.0, 0.1], [0.0, 1.0]], got {describe(value)}")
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



# --------------------------------------------------------------------- value descriptions


def one_line(text: str) -> str:
    return " ".join(str(text).split())


def short(text: str, limit: int = 40) -> str:
    r = repr(text)
    return r if len(r) <= limit else r[: limit - 4] + "...'"


def describe(value: Any) -> str:
    """A short description of a YAML value that never walks a (possibly huge) container."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return f"boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        return f"string {short(value)}"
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


def fmt(x: float) -> str:
    return f"{x:.6g}"
