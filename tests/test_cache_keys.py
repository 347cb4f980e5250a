"""Cache keys (sweep.slice_key): every input that changes a slice's numbers changes its key
(a key that dropped a field would serve stale numbers with every other test green), and
what does not change them (the name, key order, the simulation settings, the other slices
of the sweep) leaves the key alone, so overlapping configs share slices."""
from __future__ import annotations

import numpy as np
import pytest

from securetrack_cli.scenario.load import loads_config
from securetrack_cli.workflows.keys import sweep_slice_key as slice_key

from clikit import run, write

BASE = """\
name: base
model: {mass: 0.468, gravity: 9.81, drag: [1.0, 1.0, 1.0], sample_time: 0.1}
measured: all
noise: {process: 1.0, gps: 1.0, camera: 4.0}
wait: [0, 1]
alpha: [0.0, 0.5]
grid:
  p: {start: 0.0, stop: 1.0, step: 0.5}
  q: {start: 0.0, stop: 1.0, step: 0.5}
solver: {tol: 1.0e-9, max_iter: 100000}
"""


def _diag(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _matrix(m: np.ndarray) -> str:
    return "[" + ", ".join(_diag(row) for row in m) + "]"


_W = np.eye(12)
_W[0, 6] = _W[6, 0] = 0.1  # one off-diagonal entry (x with x_dot), still SPD

#: (what, old text, new text): each changes the numbers of every slice
MISSES = [
    ("model.mass", "mass: 0.468", "mass: 0.5"),
    ("model.gravity", "gravity: 9.81", "gravity: 9.8"),
    ("one drag entry", "drag: [1.0, 1.0, 1.0]", "drag: [1.0, 1.1, 1.0]"),
    ("model.sample_time", "sample_time: 0.1", "sample_time: 0.05"),
    ("measured", "measured: all", "measured: [x, y, z, roll, pitch, yaw]"),
    ("one process-noise diagonal entry", "process: 1.0",
     "process: " + _diag([1.0] * 11 + [1.5])),
    ("one process-noise off-diagonal entry", "process: 1.0", "process: " + _matrix(_W)),
    ("one GPS-noise entry", "gps: 1.0", "gps: " + _diag([1.0] * 5 + [2.0] + [1.0] * 6)),
    ("one camera-noise entry", "camera: 4.0", "camera: " + _diag([4.0] * 11 + [4.5])),
    ("grid.p step", "p: {start: 0.0, stop: 1.0, step: 0.5}",
     "p: {start: 0.0, stop: 1.0, step: 0.25}"),
    ("grid.q stop", "q: {start: 0.0, stop: 1.0, step: 0.5}",
     "q: {start: 0.0, stop: 0.5, step: 0.5}"),
    ("solver.tol", "tol: 1.0e-9", "tol: 1.0e-10"),
    ("solver.max_iter", "max_iter: 100000", "max_iter: 99999"),
]

#: (what, old text, new text): none changes the numbers of the slices both configs have
HITS = [
    ("name", "name: base", "name: renamed"),
    ("key order", "solver: {tol: 1.0e-9, max_iter: 100000}\n",
     "solver: {max_iter: 100000, tol: 1.0e-9}\n"),
    ("simulation settings", "solver:", "simulation: {runs: 7, seed: 3, duration: 5.0}\nsolver:"),
    ("initial covariance (simulation only)", "camera: 4.0}", "camera: 4.0, initial: 2.0}"),
    ("more alphas and waits", "wait: [0, 1]\nalpha: [0.0, 0.5]",
     "wait: [0, 1, 3]\nalpha: [0.0, 0.25, 0.5]"),
    ("a number written another way", "gravity: 9.81", "gravity: 981.0e-2"),
]


def _keys(text: str) -> dict[tuple[int, float], str]:
    s = loads_config(text)
    return {(int(d), float(a)): slice_key(s, d, a) for d in s.wait for a in s.alpha}


def test_the_base_keys_differ_between_slices():
    keys = _keys(BASE)
    assert len(set(keys.values())) == len(keys) == 4


@pytest.mark.parametrize("what,old,new", MISSES, ids=[m[0] for m in MISSES])
def test_a_change_that_alters_the_numbers_misses_the_cache(what, old, new):
    assert old in BASE
    base, changed = _keys(BASE), _keys(BASE.replace(old, new))
    for slice_, key in changed.items():
        assert key != base.get(slice_), f"{what}: slice {slice_} would be served stale"


@pytest.mark.parametrize("what,old,new", HITS, ids=[h[0] for h in HITS])
def test_a_change_that_keeps_the_numbers_hits_the_cache(what, old, new):
    assert old in BASE
    base, changed = _keys(BASE), _keys(BASE.replace(old, new))
    for slice_, key in base.items():
        assert changed[slice_] == key, f"{what}: slice {slice_} needlessly recomputed"


def test_through_the_cli_a_renamed_config_hits_and_one_noise_entry_misses(capsys, isolated):
    base = write("base.yaml", BASE)
    renamed = write("renamed.yaml", BASE.replace("name: base", "name: renamed"))
    noisier = write("noisier.yaml", BASE.replace("gps: 1.0", "gps: " + _diag([1.0] * 11 + [1.01])))
    cache = ["--cache-dir", "cache", "-q", "-j", "1"]
    rc, out, err = run(capsys, "sweep", base, *cache)
    assert rc == 0 and "4 computed" in out, err
    rc, out, err = run(capsys, "sweep", renamed, *cache)
    assert rc == 0 and "all from cache" in out, err
    rc, out, err = run(capsys, "sweep", noisier, *cache)
    assert rc == 0 and "4 computed, 0 from cache" in out, err


def _key_with_solver(scenario, wait: int, alpha: float, solver: str) -> str:
    """slice_key's payload rebuilt here, with a given solver version."""
    import hashlib
    import json

    payload = {"physics": scenario.physics_sha256(),
               "p": [repr(float(v)) for v in scenario.p],
               "q": [repr(float(v)) for v in scenario.q],
               "tol": repr(float(scenario.tol)), "max_iter": int(scenario.max_iter),
               "solver": solver, "wait": int(wait), "alpha": repr(float(alpha))}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def test_a_general_kernel_change_misses_only_the_general_scenarios_cache():
    """The general kernel's numbers moved (at 1e-15): its scenarios' keys carry its own
    version, while the paper's scenario keeps the key it had (solver "2"), so Fig. 2's
    cache stays valid."""
    paper = loads_config(BASE)
    assert slice_key(paper, 1, 0.5) == _key_with_solver(paper, 1, 0.5, "2")
    bursty = loads_config(BASE + "attack: {model: bursty, correlation: 0.5}\n")
    assert slice_key(bursty, 1, 0.5) != _key_with_solver(bursty, 1, 0.5, "2")
    assert slice_key(bursty, 1, 0.5) == _key_with_solver(bursty, 1, 0.5, "2+general3")
