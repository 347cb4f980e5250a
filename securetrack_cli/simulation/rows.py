"""Each mode's measurement rows, labelled with the sensor and the sensor row they read (the
integrity attacks' view of :class:`inputs.SensorLayout`: which rows a spoof corrupts and a
detector tests)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .inputs import SensorLayout


@dataclass(frozen=True, eq=False)
class _Rows:
    """One mode's measurement, labelled: C (b, n), R (b, b), F (b, b), the noise columns,
    the sensor (index in system.sensors) and its row of each of the b rows."""

    c: np.ndarray
    r: np.ndarray
    f: np.ndarray
    cols: np.ndarray
    sensor: np.ndarray
    row: np.ndarray


def mode_table(layout: SensorLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sensor, phase, jam) of each mode 1..n_modes (index 0 unused), from the layout's
    code tables (a mode that does not depend on the jam gets jam 0)."""
    sensor = np.zeros(layout.n_modes + 1, np.int64)
    phase = np.zeros(layout.n_modes + 1, np.int64)
    jam = np.zeros(layout.n_modes + 1, np.int64)
    for s, table in enumerate(layout.code):
        for ph in range(table.shape[0]):
            for a in (1, 0):
                m = table[ph, a]
                sensor[m], phase[m], jam[m] = s, ph, a
    return sensor, phase, jam


def labelled_rows(system, layout: SensorLayout) -> dict[int, _Rows]:
    """Every measuring mode's rows with their sensor and sensor row, in the order of
    :meth:`SensorLayout.build` (the active selectable sensor's rows at its measuring
    phase, then each always-on sensor's, each unless jammed with loss)."""
    sel, always = list(system.selectable), list(system.always_on)
    b_sel = max(system.sensors[i].rows for i in sel)
    offsets, off = {}, b_sel
    for i in always:
        offsets[i] = off
        off += system.sensors[i].rows
    ms, mph, mjam = mode_table(layout)
    out = {}
    for m, pat in layout.patterns.items():
        s, ph, a = int(ms[m]), int(mph[m]), bool(mjam[m])
        ids, rows = [], []
        parts = ([sel[s]] if ph == layout.waits[s] else []) + always
        for i in parts:
            sen = system.sensors[i]
            if a and sen.jam == "loss":
                continue
            ids += [i] * sen.rows
            rows += list(range(sen.rows))
        cols = np.arange(layout.b_max) if pat.columns is None else np.asarray(pat.columns)
        if len(ids) != pat.c.shape[0]:  # pragma: no cover - the layout's rule changed
            raise ValueError(f"mode {m}: {len(ids)} labelled rows for {pat.c.shape[0]}")
        out[m] = _Rows(pat.c, pat.r, pat.f, cols[:len(ids)], np.array(ids, np.int64),
                       np.array(rows, np.int64))
    return out
