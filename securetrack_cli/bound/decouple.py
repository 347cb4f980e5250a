"""Decoupling: eq. (22) split into independent blocks found from the matrices' sparsity.

States i, j are coupled if A or W links them; a sensor's measurement row couples the
states it reads; a sensor's noise covariance couples its rows. The bound is block
diagonal over the connected components of that graph and J is the sum of the blocks'
traces. Blocks equal up to a sign change of states (and of the matching measurement rows)
are solved once, with a multiplicity: the quadrotor with diagonal W and V splits into
x-pitch, y-roll (equal to x-pitch up to signs), z and yaw. A system that does not decouple
is one block.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from ..model.system import Sensor, System

#: Blocks of more states than this are not tested for sign equivalence (2^n sign patterns).
MAX_EQUIVALENCE_STATES = 8


@dataclass(frozen=True, eq=False)
class Block:
    """One independent component: ``states`` of the full system, its sub-system (every
    sensor keeps its flags, with the rows that read these states), and how many equal
    components it stands for."""

    states: tuple[int, ...]
    system: System
    multiplicity: int = 1


def connected_components(size: int, links) -> list[list[int]]:
    """The connected components of the graph on nodes 0..size-1 with edges ``links``
    (pairs), each a sorted list, in the order of their smallest node (union-find)."""
    parent = list(range(size))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in links:
        parent[find(int(i))] = find(int(j))
    groups: dict[int, list[int]] = {}
    for node in range(size):
        groups.setdefault(find(node), []).append(node)
    return sorted(groups.values())


def decouple(system: System) -> list[Block]:
    """The independent blocks of ``system`` (see the module docstring), computed once per
    System object and kept with it (also across pickling to worker processes)."""
    cached = system.__dict__.get("_blocks")
    if cached is None:
        cached = _decouple(system)
        object.__setattr__(system, "_blocks", cached)  # not a field: eq and repr unchanged
    return cached


def _decouple(system: System) -> list[Block]:
    n = system.n_states
    offsets = np.cumsum([0] + [s.rows for s in system.sensors])
    links = [(i, j) for mat in (system.a, system.w) for i, j in zip(*np.nonzero(mat))]
    for s, off in zip(system.sensors, offsets):
        links += [(n + off + r, c) for r, c in zip(*np.nonzero(s.c))]
        links += [(n + off + r1, n + off + r2) for r1, r2 in zip(*np.nonzero(s.noise))]
    blocks: list[Block] = []
    for nodes in connected_components(n + int(offsets[-1]), links):
        states = tuple(i for i in nodes if i < n)
        if not states:  # rows reading nothing carry no information
            continue
        node_set = set(nodes)
        sensors = []
        for s, off in zip(system.sensors, offsets):
            rows = [r for r in range(s.rows) if n + int(off) + r in node_set]
            sensors.append(Sensor(s.name, s.c[np.ix_(rows, states)], s.noise[np.ix_(rows, rows)],
                                  jam=s.jam, always_on=s.always_on, wait=s.wait))
        sub = System(system.a[np.ix_(states, states)], system.w[np.ix_(states, states)],
                     tuple(sensors), system.attack)
        for k, other in enumerate(blocks):
            if _equivalent(sub, other.system):
                blocks[k] = Block(other.states, other.system, other.multiplicity + 1)
                break
        else:
            blocks.append(Block(states, sub))
    return blocks


def _same(u: np.ndarray, v: np.ndarray) -> bool:
    """Equal up to the rounding of, e.g., a matrix exponential (1e-13 of the largest entry)."""
    if u.shape != v.shape:
        return False
    scale = max(float(np.max(np.abs(u), initial=0.0)), float(np.max(np.abs(v), initial=0.0)))
    return bool(np.all(np.abs(u - v) <= 1e-13 * scale))


def _equivalent(x: System, y: System) -> bool:
    """True if y = x after flipping the signs of some states (and of sensor rows)."""
    n = x.n_states
    if y.n_states != n or n > MAX_EQUIVALENCE_STATES \
            or any(s.rows != t.rows for s, t in zip(x.sensors, y.sensors)):
        return False
    for signs in product((1.0, -1.0), repeat=n):
        t = np.array(signs)
        tt = np.outer(t, t)
        if not (_same(x.a * tt, y.a) and _same(x.w * tt, y.w)):
            continue
        if all(_sensor_equivalent(s, u, t) for s, u in zip(x.sensors, y.sensors)):
            return True
    return False


def _sensor_equivalent(s: Sensor, u: Sensor, t: np.ndarray) -> bool:
    ct = s.c * t[None, :]
    rs = np.ones(s.rows)
    for row in range(s.rows):
        if _same(ct[row], u.c[row]):
            continue
        if _same(-ct[row], u.c[row]):
            rs[row] = -1.0
        else:
            return False
    return _same(s.noise * np.outer(rs, rs), u.noise)
