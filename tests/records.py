"""Field-by-field equality of result objects (``securetrack_cli.data``), for the tests that
read back what was written: arrays equal with NaN equal to NaN and of the same shape,
dicts key by key (in any order, as dict equality), dataclasses field by field (``skip`` names fields left out, e.g. the
provenance's path, which a result in memory does not have; a field declared with
``compare=False``, such as the provenance's ``names``, is not part of the value)."""
from __future__ import annotations

import dataclasses

import numpy as np


def differences(a, b, where: str = "", skip: tuple[str, ...] = ()) -> list[str]:
    """Where ``a`` and ``b`` differ, as readable paths (empty: equal)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return [f"{where}: {type(a).__name__} vs {type(b).__name__}"]
        out = []
        for f in dataclasses.fields(a):
            if f.name not in skip and f.compare:  # compare=False: not the result's value
                out += differences(getattr(a, f.name), getattr(b, f.name),
                                   f"{where}.{f.name}", skip)
        return out
    if isinstance(a, dict):  # as dict equality: the same keys, in any order
        if not isinstance(b, dict) or set(a) != set(b):
            return [f"{where}: keys {list(a)} vs {list(b) if isinstance(b, dict) else b!r}"]
        return [d for k in a for d in differences(a[k], b[k], f"{where}[{k!r}]", skip)]
    if a is None or b is None:
        return [] if a is b else [f"{where}: {a!r} vs {b!r}"]
    if isinstance(a, (str, bytes)):
        return [] if a == b else [f"{where}: {a!r} vs {b!r}"]
    x, y = np.asarray(a), np.asarray(b)
    if x.shape != y.shape:
        return [f"{where}: shape {x.shape} vs {y.shape}"]
    if x.dtype.kind in "fc" or y.dtype.kind in "fc":
        same = np.array_equal(x, y, equal_nan=True)
    else:
        same = np.array_equal(x, y)
    return [] if same else [f"{where}: values differ"]


def assert_same(a, b, skip: tuple[str, ...] = ()) -> None:
    found = differences(a, b, type(a).__name__, skip)
    assert not found, "\n".join(found)
