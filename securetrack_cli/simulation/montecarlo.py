"""Closed-loop Monte Carlo of the LQG tracker under jamming (paper V-C), for the paper's
two sensors or any :class:`model.system.System`: every policy on the same runs.

Pure numerics: arrays in, arrays out (no files, no configuration parsing).

Per run: the plant (:mod:`plant`: linear, eq. 1, or the quadrotor's rigid body of
eqs. 25-26), the mode path of the sensor-selection chain and the jam sequence
(:mod:`inputs`), the measurements of each step's pattern, the time-varying Kalman filter
of eqs. (17)-(19) that knows the pattern (a missing measurement is C_r = 0 exactly), and
the tracker of eq. (15) with the feed-forward of eq. (11) (:mod:`tracker`).

Conventions
-----------
* x^(k) is the one-step predictor based on I_k = {y_0^{k-1}, r_0^{k-1}, ...} (Section IV):
  x^(0) = the mean initial state (0 unless simulation.initial), Pi_0 = X0; u(k) uses
  x^(k); then y(k) updates it and eq. (17) predicts
  x^(k+1) = A [x^(k) + K_k (y(k) - C_r x^(k))] + B u(k) with Pi_{k+1} of eq. (18).
  trace_cov[k] = tr(Pi_k), the quantity bounded by J_est = tr(Pibar) (eqs. 20-22).
* The circle is tracked on the reference states (default x, y, z); a state named
  ``v<name>`` (vx for x) follows the circle's velocity; ``position`` holds the reference
  states.
* Per-run cost (eq. 7 for one run): cost = (1/T) sum_{k=0}^{T-1} ||x(k) - d_k||_Q^2 +
  ||u(k)||_R^2 with T = steps and u the deviation input.

Reproducibility: every run draws its own random numbers (:func:`inputs.draw_runs`, common
to all policies). Runs are processed in fixed chunks of ``CHUNK_RUNS``; the closed loop
runs in a compiled kernel (:mod:`kernel`) that computes each run on its own, so the
results do not depend on ``n_jobs`` (bit for bit) nor on the chunking.

Speed: the filter's covariance is block diagonal over the connected components of the
states coupled by A, W, X0 and the sensors (the quadrotor: x-pitch, y-roll, z, yaw), and
every sensor reads states by name; the kernel works block by block on sparse A and C_r.
:func:`plain.simulate_plain` is the textbook yardstick (benchmarks/bench_simulate.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..bound import solve as bound
from ..bound.kernels.compile import Kernel, ensure_compiled
from ..data.simulate import Adaptation, Detection, PolicyRun, SimulateData
from ..model import chain
from ..model.system import CONTROLLERS, ESTIMATORS, Plant, Sensor, System
from .inputs import (Draws, SensorLayout, SimulationInputs, square_root_factor, mode_dtype, as_policy,
                     draw_runs, mode_paths_compiled, scheduled_attack)
from .plant import RIGID_BODY, check_plant, nonlinear_step, uses_rigid_body
from .tracker import Tracker

#: Runs per work unit (one chunk); fixed so the partition never depends on the workers.
CHUNK_RUNS = 125
#: The steady window's start when no simulation.settle is given [s]: the position error
#: statistics "after the transient" and the steady mean of tr(Pi_k) start at this time.
SETTLE_TIME = 10.0

#: The compiled closed loop (:mod:`securetrack_cli.simulation.kernel`), for
#: :func:`~securetrack_cli.bound.kernels.compile.ensure_compiled`.
SIMULATION = Kernel("the Monte Carlo kernel", "securetrack_cli.simulation.kernel", "run_steps",
                    "securetrack_cli.simulation.montecarlo:warmup", 15)
#: The compiled closed loop under an integrity attack (:mod:`.guarded`).
INTEGRITY = Kernel("the integrity closed loop", "securetrack_cli.simulation.guarded",
                   "run_integrity", "securetrack_cli.simulation.montecarlo:warmup_integrity", 30)


def _rowmul(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """x @ m.T row by row (einsum: each row's rounding independent of the row count)."""
    return np.einsum("ij,kj->ik", x, m)


@dataclass(frozen=True, eq=False)
class _Compiled:
    """A layout and inputs prepared for :func:`kernel.run_steps`: states permuted into
    the blocks of the covariance (``perm``; ``blo``, ``bhi``), every matrix permuted alike,
    the patterns' rows grouped by block, sparse matrices as CSR."""

    perm: np.ndarray
    args: tuple          # the constant arguments after d, in run_steps' order
    x0_factor: np.ndarray
    fw: np.ndarray
    pos: np.ndarray
    codes: tuple         # the mode of each pattern, in the kernel's pattern order
    row_order: tuple     # per pattern: its rows (the layout's order) in the kernel's order

    @classmethod
    def build(cls, inputs: SimulationInputs, tracker: Tracker, layout: SensorLayout) -> "_Compiled":
        from .kernel import csr

        n = inputs.A.shape[0]
        codes = sorted(layout.patterns)
        pats = [layout.patterns[c] for c in codes]
        blocks = _covariance_blocks(n, [inputs.A, inputs.W, inputs.X0], pats)
        perm = np.concatenate(blocks)
        iperm = np.argsort(perm)
        blo = np.cumsum([0] + [len(b) for b in blocks[:-1]]).astype(np.int64)
        bhi = (blo + [len(b) for b in blocks]).astype(np.int64)
        block_of = np.empty(n, dtype=np.int64)
        for j, blk in enumerate(blocks):
            block_of[blk] = j
        sq = lambda m: np.ascontiguousarray(np.asarray(m, dtype=float)[perm][:, perm])  # noqa: E731
        n_pat = max(len(pats), 1)
        bmax = max([1] + [p.c.shape[0] for p in pats])
        mode_pat = np.full(layout.n_modes + 1, -1, dtype=np.int64)
        rptr = np.zeros((n_pat, len(blocks) + 1), dtype=np.int64)
        rpat = np.zeros((n_pat, bmax, bmax))
        fpat = np.zeros((n_pat, bmax, layout.b_max))
        cols = np.zeros((n_pat, layout.b_max), dtype=np.int64)
        sparse, orders = [], []
        for k, (code, pat) in enumerate(zip(codes, pats)):
            m = pat.c.shape[0]
            mode_pat[code] = k
            c = pat.c[:, perm]
            row_block = np.array([block_of[np.flatnonzero(pat.c[r])].min()
                                  if np.any(pat.c[r]) else 0 for r in range(m)])
            order = np.argsort(row_block, kind="stable")
            orders.append(order)
            rptr[k] = np.searchsorted(row_block[order], np.arange(len(blocks) + 1))
            sparse.append(csr(c[order]))
            rpat[k, :m, :m] = pat.r[order][:, order]
            cz = np.arange(m) if pat.columns is None else pat.columns
            fpat[k, :m, :m] = pat.f[order]
            cols[k, :m] = cz
        nnz = max([1] + [s[1].size for s in sparse])
        c_ptr = np.zeros((n_pat, bmax + 1), dtype=np.int64)
        c_idx = np.zeros((n_pat, nnz), dtype=np.int64)
        c_val = np.zeros((n_pat, nnz))
        for k, (ptr, idx, val) in enumerate(sparse):
            c_ptr[k, :ptr.size] = ptr
            c_ptr[k, ptr.size:] = ptr[-1]
            c_idx[k, :idx.size] = idx
            c_val[k, :val.size] = val
        fw = square_root_factor(inputs.W)
        args = (np.ascontiguousarray(tracker.K[:, perm]), *csr(sq(inputs.Q)),
                np.ascontiguousarray(inputs.R, dtype=float),
                *csr(np.asarray(inputs.B)[perm]), *csr(sq(inputs.A)), sq(inputs.W),
                *csr(fw[perm]), blo, bhi, mode_pat, rptr, c_ptr, c_idx, c_val, rpat, fpat,
                cols)
        pos = iperm[list(inputs.position_index)].astype(np.int64)
        return cls(perm, args, square_root_factor(inputs.X0), fw, pos, tuple(codes),
                   tuple(orders))

    def integrity_arguments(self, inputs: SimulationInputs, layout: SensorLayout,
                            integrity) -> tuple:
        """The arguments of :func:`guarded.run_integrity` after ``pos``."""
        from . import guarded
        from .rows import labelled_rows

        rows = labelled_rows(inputs.system, layout)
        labels = [(rows[c].sensor[o], rows[c].row[o]) for c, o in zip(self.codes, self.row_order)]
        return guarded.arguments(integrity, inputs.system, layout, labels, self.perm,
                                 inputs.steps, inputs.sample_time)


def _covariance_blocks(n: int, matrices, patterns) -> list[np.ndarray]:
    """The connected components of the states coupled by A, W, X0 (nonzero entries) and
    by each pattern (the states one C_r row reads; rows correlated through R_r): the
    filter's covariance stays block diagonal over them. Sorted lists of state indices."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(group) -> None:
        group = [int(g) for g in group]
        for g in group[1:]:
            ri, rj = find(group[0]), find(g)
            if ri != rj:
                parent[rj] = ri

    for m in matrices:
        for i, j in zip(*np.nonzero(np.asarray(m))):
            union((i, j))
    for pat in patterns:
        support = [np.flatnonzero(row) for row in pat.c]
        for sup in support:
            union(sup)
        for r, s in zip(*np.nonzero(pat.r)):
            union(np.concatenate([support[r][:1], support[s][:1]]))
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted((np.array(g, dtype=np.int64) for g in groups.values()), key=lambda g: g[0])


def simulate_batch(inputs: SimulationInputs, tracker: Tracker, policy, alpha: float,
                   wait: int, draws: Draws, plant: str = "linear",
                   layout: SensorLayout | None = None,
                   alpha_true: np.ndarray | None = None, estimator: str = "kf",
                   integrity=None) -> dict:
    """One policy (P (N, N), or (p, q) for N = 2) on the runs of ``draws``, in the compiled
    kernel :func:`kernel.run_steps` (each run on its own). Returns a dict of the
    PolicyRun arrays (position, error, trace_cov, sensor, attack, cost).

    ``policy`` may also be a mode sampler (e.g. :class:`policy.adaptive.AdaptivePolicy`):
    an object whose ``sample(attack, u_switch, layout) -> (modes, extra)`` gives the mode path
    (numbered by ``layout``) from the same uniforms; its ``extra`` arrays (runs, ...) are
    returned too. ``alpha_true`` (steps,): the true jam rate per step (a time-varying
    attacker, :func:`scheduled_attack`); ``alpha`` is then not used for the draws.
    ``estimator`` "ekf", a time-varying ``tracker`` (:class:`ltv.TrajectoryTracker`) or
    ``integrity`` (a :class:`spoof.Integrity`: spoofer, detector; adds statistic, alarm
    and, with a spoof, spoof_effect: position minus that of the same runs unspoofed):
    the numpy loop of :func:`flight.fly` on the same modes and draws, with any of them
    together; the integrity attack alone on the linear plant (but the stealthy spoofer)
    flies in the compiled :func:`guarded.run_integrity`."""
    from . import kernel as simkernel

    check_plant(inputs, plant)
    layout = layout or SensorLayout.build(inputs.system, wait)
    steps = inputs.steps
    runs, n = draws.z0.shape
    extra: dict = {}
    if hasattr(policy, "sample") or alpha_true is not None:
        memory = float(inputs.system.attack.memory)
        attack = (draws.attack(alpha, memory) if alpha_true is None
                  else scheduled_attack(draws.u_attack, alpha_true, memory))
        if hasattr(policy, "sample"):
            modes, extra = policy.sample(attack, draws.u_switch, layout)
        else:
            sensor, phase = chain.sample_phases(as_policy(policy, inputs.system.n_selectable),
                                                layout.waits, draws.u_switch)
            modes = layout.modes(sensor, phase, attack)
    else:
        policy = as_policy(policy, inputs.system.n_selectable)
        modes, attack = mode_paths_compiled(inputs, layout, policy, alpha, draws)
    sensor = modes.astype(mode_dtype(layout.n_modes))
    guarded = guarded_flight(integrity, plant, estimator, tracker)
    if (integrity is not None and not guarded) or estimator != "kf" or \
            not isinstance(tracker, Tracker):
        from .flight import fly

        law = None
        if integrity is not None and integrity.spoof is not None and \
                integrity.spoof.kind == "stealthy" and not hasattr(policy, "sample"):
            law = mode_law(inputs.system, as_policy(policy, inputs.system.n_selectable),
                           alpha, wait)
        res = fly(inputs, tracker, modes, attack, draws, layout, integrity, plant, estimator,
                  law)
        if integrity is None:   # no detector: the loop's arrays, nothing more
            del res["statistic"], res["alarm"]
        elif integrity.spoof is None:
            # without a spoof, a run the reaction never touched (no alarm, or on_alarm none)
            # is the jammer's run: its numbers are those of the run without a detector
            # (the compiled kernel's for hover + kf), bit for bit
            clean = simulate_batch(inputs, tracker, policy, alpha, wait, draws, plant, layout,
                                   alpha_true, estimator)
            same = (np.ones(runs, bool) if integrity.detector.on_alarm == "none"
                    else ~res["alarm"].any(axis=1))
            for key in ("position", "error", "trace_cov", "cost"):
                res[key][same] = clean[key][same]
        else:
            res["spoof_effect"] = _spoof_effect(res, inputs, tracker, policy, alpha, wait,
                                                draws, plant, layout, alpha_true, estimator,
                                                integrity)
        return dict(res, **extra)
    comp = _Compiled.build(inputs, tracker, layout)
    perm = comp.perm
    x = np.ascontiguousarray(_rowmul(draws.z0, comp.x0_factor)[:, perm])
    xhat = np.zeros((runs, n))
    mean = inputs.initial_mean(tracker.d[0])
    if mean is not None:  # simulation.initial: the runs and the filter start from the mean
        x = np.ascontiguousarray(x + mean[perm])
        xhat += mean[perm]
    pi = np.ascontiguousarray(np.broadcast_to(np.asarray(inputs.X0)[perm][:, perm], (runs, n, n)))
    position = np.empty((runs, steps + 1, comp.pos.size))
    trace_cov = np.empty((runs, steps + 1))
    cost = np.zeros(runs)
    u = np.zeros((runs, inputs.B.shape[1]))
    modes64 = np.ascontiguousarray(modes, dtype=np.int64)
    ff = np.ascontiguousarray(tracker.ff, dtype=float)
    d = np.ascontiguousarray(tracker.d[:, perm])
    zv = np.ascontiguousarray(draws.zv, dtype=float)
    zw = np.ascontiguousarray(draws.zw, dtype=float)
    run = simkernel.run_steps
    if guarded:   # the spoof, the detector and its reaction beside the kernel's step
        from .guarded import run_integrity

        flown = np.empty((runs, steps), np.int64)
        statistic = np.empty((runs, steps))
        alarm = np.empty((runs, steps), np.bool_)
        twin = integrity.spoof is not None   # and the same runs unspoofed, in one pass
        twin_position = np.empty_like(position) if twin else np.empty((0, 0, 0))
        run_integrity(modes64, np.ascontiguousarray(attack, dtype=np.bool_), pi, xhat, x, zv,
                      zw, ff, d, *comp.args, comp.pos,
                      *comp.integrity_arguments(inputs, layout, integrity), twin,
                      trace_cov, position, cost, flown, statistic, alarm, twin_position)
        sensor = flown.astype(mode_dtype(layout.n_modes))
        extra = dict(extra, statistic=statistic, alarm=alarm)
        if twin:   # the deviation the spoof causes
            extra["spoof_effect"] = position - twin_position
    elif plant == "linear":
        run(0, steps, modes64, pi, xhat, x, zv, zw, ff, d, *comp.args, comp.pos, True,
            trace_cov, position, cost, u)
    else:  # the kernel filters, numpy flies the rigid body; NaN runs are counted later
        iperm = np.argsort(perm)
        for k in range(steps):
            run(k, k + 1, modes64, pi, xhat, x, zv, zw, ff, d, *comp.args, comp.pos, False,
                trace_cov, position, cost, u)
            with np.errstate(over="ignore", invalid="ignore"):
                xo = nonlinear_step(x[:, iperm], u, inputs.params, inputs.sample_time) \
                    + _rowmul(zw[:, k], comp.fw)
            x = np.ascontiguousarray(xo[:, perm])
    position[:, steps] = x[:, comp.pos]
    trace_cov[:, steps] = np.trace(pi, axis1=1, axis2=2)
    error = np.linalg.norm(position - tracker.d[None, :steps + 1, list(inputs.position_index)],
                           axis=2)
    return dict(position=position, error=error, trace_cov=trace_cov,
                sensor=sensor, attack=attack, cost=cost / steps, **extra)


def guarded_flight(integrity, plant: str, estimator: str, tracker) -> bool:
    """Whether the compiled integrity loop (:mod:`.guarded`, imported only for an integrity
    attack) flies ``integrity`` on this plant, estimator and tracker: the linear plant, the
    KF and the hover tracker; every other flight with an integrity attack is
    :func:`flight.fly`'s."""
    if integrity is None or plant != "linear" or estimator != "kf" or \
            not isinstance(tracker, Tracker):
        return False
    from .guarded import flies

    return flies(integrity)


def _spoof_effect(res: dict, inputs, tracker, policy, alpha, wait, draws, plant, layout,
                  alpha_true, estimator, integrity) -> np.ndarray:
    """The deviation the spoof causes (runs, steps + 1, reference states): the position of
    ``res`` minus that of the same runs flown without the spoof (without a reaction the
    detector changes nothing: the runs without it, bit for bit)."""
    from .spoof import Integrity

    unspoofed = None if integrity.detector.on_alarm == "none" else \
        Integrity(None, integrity.detector)
    clean = simulate_batch(inputs, tracker, policy, alpha, wait, draws, plant, layout,
                           alpha_true, estimator, unspoofed)
    return res["position"] - clean["position"]


# --------------------------------------------------------------------------- driver


def _chunk_job(inputs: SimulationInputs, tracker: Tracker, policies: dict, alpha: float,
               wait: int, seed: int, runs: int, alpha_true, lo: int, hi: int, plant: str,
               estimator: str = "kf", integrity=None):
    """Runs lo..hi-1 of every policy (one work unit: the same draws for every policy)."""
    layout = SensorLayout.build(inputs.system, wait)
    draws = draw_runs(seed, runs, range(lo, hi), inputs.A.shape[0], layout.b_max, inputs.steps)
    res = {name: simulate_batch(inputs, tracker, pol, alpha, wait, draws, plant, layout,
                                alpha_true, estimator, integrity)
           for name, pol in policies.items()}
    return lo, hi, res


def mode_law(system: System, policy: np.ndarray, alpha: float, wait: int) -> np.ndarray:
    """(n_modes + 1,) the stationary probability of each 1-based mode of the chain of
    ``policy`` (N, N) at ``alpha``, ``wait`` (index 0 unused)."""
    law = chain.stationary_from_matrix(chain.general_transition_matrix(system, policy,
                                                                       alpha, wait))
    return np.concatenate([[0.0], np.asarray(law, float)])


def _warmup_case() -> tuple[SimulationInputs, Draws]:
    """A two-state system of two sensors and one run of two steps: the kernels' warm-up."""
    a = np.array([[1.0, 0.1], [0.0, 1.0]])
    plant = Plant(a, np.array([[0.0], [0.1]]), 0.1, ("s1", "s2"))
    eye = np.eye(2)
    system = System(a, eye, (Sensor("one", eye, eye, jam="loss"), Sensor("two", eye[:1], eye[:1, :1])))
    inputs = SimulationInputs(plant, system, eye, eye, np.eye(1), reference_states=("s1", "s2"),
                              center=(0.0, 0.0), radius=1.0, period=1.0, duration=0.2)
    return inputs, draw_runs(0, 1, [0], 2, 2, inputs.steps)


def warmup() -> None:
    """Compile (or load from numba's on-disk cache) the closed-loop kernel before workers
    start, with the argument types :func:`simulate_batch` passes (one compiled variant)."""
    inputs, draws = _warmup_case()
    simulate_batch(inputs, Tracker.build(inputs), (0.5, 0.5), 0.5, 0, draws)
    mode_paths_compiled(inputs, SensorLayout.build(inputs.system, 0),
                        as_policy((0.5, 0.5), 2), 0.5, draws)


def warmup_integrity() -> None:
    """Compile (or load) the integrity closed loop (:mod:`.guarded`) with the argument
    types :func:`simulate_batch` passes (one compiled variant)."""
    from .spoof import Detector, Integrity, Spoof

    inputs, draws = _warmup_case()
    integrity = Integrity(Spoof(0, np.array([0]), "bias", 0, 2, 0.0, np.ones(1), None),
                          Detector("chi2", (0,)))
    simulate_batch(inputs, Tracker.build(inputs), (0.5, 0.5), 0.5, 0, draws,
                   integrity=integrity)


def policy_bounds(inputs: SimulationInputs, policies: np.ndarray, alpha: float,
                  wait: int) -> np.ndarray:
    """J_est (eq. 22) of each switching matrix of ``policies`` (K, N, N), shape (K,)."""
    policies = np.asarray(policies, dtype=float)
    return np.asarray(bound.j_est_matrices(inputs.system, policies, alpha=alpha, wait=wait),
                      dtype=float)


def run_policies(inputs: SimulationInputs, policies: Mapping[str, object],
                 alpha: float, wait: int, runs: int, seed: int, plant: str = "linear",
                 progress: Callable[[int], None] | None = None,
                 chunk_runs: int = CHUNK_RUNS, alpha_true: np.ndarray | None = None,
                 map_chunks: Callable | None = None, controller: str = "hover",
                 estimator: str = "kf", integrity=None, tracker=None) -> SimulateData:
    """Monte Carlo of every policy {name: P (N, N) or (p, q)} on the same ``runs`` runs, as
    a :class:`~securetrack_cli.data.simulate.SimulateData` (``info`` None: the core knows no
    provenance).

    alpha: stationary jam probability; wait: S2's wait (the paper's D); plant: "linear"
    (eq. 1) or "nonlinear" (eqs. 25-26, the quadrotor only); the runs are computed in
    chunks of ``chunk_runs``, by ``map_chunks(func, calls)`` (an iterator of func(*args)
    for every args of calls, in any order: e.g. on worker threads; default here, one after
    another); results do not depend on it. progress: called in this process as progress(k)
    each time k more runs (all policies) are done, k summing to ``runs``.
    Defences: a policy may be a mode sampler (see :func:`simulate_batch`; its p, q and
    J_bound are NaN, its alpha_hat and policy arrays are its PolicyRun.adaptive); ``alpha_true``
    (steps,): the true jam rate per step (a time-varying attacker); ``alpha`` is then the
    design alpha, and J_bound is NaN unless alpha_true is constant.
    ``controller``: "hover" (:class:`tracker.Tracker`, Lemma 4.2) or "trajectory"
    (:class:`ltv.TrajectoryTracker`), built here unless ``tracker`` is given (built for
    these inputs and controller); ``estimator``: "kf" or "ekf" (:mod:`ekf`).
    ``integrity``: a :class:`spoof.Integrity` (see :func:`simulate_batch`): each policy's
    statistic, alarms and per-run figures (:func:`detection.run_figures`) are its
    PolicyRun.detection, the spoof's offset the result's spoof_offset.
    """
    check_plant(inputs, plant)
    if controller not in CONTROLLERS or estimator not in ESTIMATORS:
        raise ValueError(f"controller must be one of {CONTROLLERS} and estimator one of "
                         f"{ESTIMATORS}, got {controller!r}, {estimator!r}")
    if runs < 1:
        raise ValueError("runs must be >= 1")
    if not policies:
        raise ValueError("no policies given")
    n_sel = inputs.system.n_selectable
    samplers = {str(k): v for k, v in policies.items() if hasattr(v, "sample")}
    if samplers and n_sel != 2:
        raise ValueError(f"policy {next(iter(samplers))!r}: mode samplers (adaptive) fly a "
                         "chain of two selectable sensors")
    mats = {}
    for name, pol in policies.items():
        if str(name) in samplers:
            continue
        try:
            mats[str(name)] = as_policy(pol, n_sel)
        except ValueError as exc:
            raise ValueError(f"policy {name!r}: {exc}") from None
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    wait = int(wait)
    if wait < 0:
        raise ValueError("wait must be >= 0")
    steps = inputs.steps
    if alpha_true is not None:
        alpha_true = np.asarray(alpha_true, dtype=float)
        if alpha_true.shape != (steps,) or np.any((alpha_true < 0) | (alpha_true > 1)):
            raise ValueError(f"alpha_true must be ({steps},) values in [0, 1]")
    if uses_rigid_body(plant, controller):
        ensure_compiled(RIGID_BODY)  # the rigid body's step and Jacobians, before workers
    if tracker is None and controller == "hover":
        tracker = Tracker.build(inputs)
    elif tracker is None:
        from .ltv import TrajectoryTracker

        tracker = TrajectoryTracker.build(inputs)
    layout = SensorLayout.build(inputs.system, wait)
    ensure_compiled(SIMULATION)  # compile/load once here, so workers only load the on-disk cache
    if guarded_flight(integrity, plant, estimator, tracker):
        ensure_compiled(INTEGRITY)
    n_ref = len(inputs.reference_states)
    out = {name: dict(position=np.empty((runs, steps + 1, n_ref)),
                      error=np.empty((runs, steps + 1)),
                      trace_cov=np.empty((runs, steps + 1)),
                      sensor=np.empty((runs, steps), mode_dtype(layout.n_modes)),
                      attack=np.empty((runs, steps), bool), cost=np.empty(runs))
           for name in list(mats) + list(samplers)}
    bounds = [(lo, min(lo + chunk_runs, runs)) for lo in range(0, runs, chunk_runs)]
    args = (inputs, tracker, {**mats, **samplers}, float(alpha), wait, int(seed), runs,
            alpha_true)
    calls = [args + (lo, hi, plant, estimator) + (() if integrity is None else (integrity,))
             for lo, hi in bounds]
    if map_chunks is None:
        results = (_chunk_job(*c) for c in calls)
    else:
        results = map_chunks(_chunk_job, calls)
    extra: dict[str, dict] = {name: {} for name in out}
    for lo, hi, res in results:
        for name, arrays in res.items():
            for key, val in arrays.items():
                if key in out[name]:
                    out[name][key][lo:hi] = val
                else:  # a sampler's own arrays
                    extra[name].setdefault(key, np.empty((runs,) + val.shape[1:], val.dtype))
                    extra[name][key][lo:hi] = val
        if progress is not None:
            progress(hi - lo)
    names = [str(k) for k in policies]
    fixed = [k for k in names if k in mats]
    jb = dict.fromkeys(names, math.nan)
    if fixed and (alpha_true is None or np.all(alpha_true == alpha_true[0])):
        alpha_b = float(alpha) if alpha_true is None else float(alpha_true[0])
        jf = policy_bounds(inputs, np.stack([mats[k] for k in fixed]), alpha_b, wait)
        jb.update({k: float(v) for k, v in zip(fixed, jf)})
    time = np.arange(steps + 1) * inputs.sample_time
    start = None if integrity is None or integrity.spoof is None else integrity.spoof.start
    pol = {}
    for name in names:
        P = mats.get(name)
        p, q = (float(P[0, 1]), float(P[1, 0])) if P is not None and n_sel == 2 \
            else (math.nan, math.nan)
        own = extra[name]
        adaptive = detection = None
        if "alpha_hat" in own:
            adaptive = Adaptation(alpha_hat=own["alpha_hat"], policy=own["policy"])
        if "statistic" in own:
            from .detection import run_figures

            figures = run_figures(time, out[name]["error"], own["statistic"], own["alarm"],
                                  start)
            detection = Detection(statistic=own["statistic"], alarm=own["alarm"], **figures)
        pol[name] = PolicyRun(p=p, q=q, J_bound=jb[name], policy=P, adaptive=adaptive,
                              detection=detection, spoof_effect=own.get("spoof_effect"),
                              **out[name])
    offset = None
    if integrity is not None and integrity.spoof is not None:
        offset = integrity.spoof.offset(steps, inputs.sample_time)
    return SimulateData(info=None, alpha=float(alpha), wait=wait, runs=int(runs),
                        steps=int(steps), seed=int(seed), plant=str(plant),
                        sample_time=float(inputs.sample_time), time=time,
                        reference=tracker.d[:steps + 1, list(inputs.position_index)].copy(),
                        policies=pol, alpha_true=alpha_true, spoof_offset=offset)


# --------------------------------------------------------------------------- summary


def policy_summaries(time: np.ndarray, policies: Mapping[str, object],
                     settle_time: float = SETTLE_TIME) -> list[dict]:
    """Per policy of ``policies`` {label: an object with attributes p, q, J_bound, error,
    cost, trace_cov, such as a :class:`~securetrack_cli.data.simulate.PolicyRun`} on the time axis ``time``
    (steps+1,) [s]: RMS position error over the run and for t >= settle_time, mean cost
    with a 95 % t confidence interval, the steady mean of tr(Pi_k) over runs and the
    steps with t >= settle_time, with its Monte Carlo standard error over runs and whether
    it had settled there (:func:`.steady.steady_trace`), J_bound = J_est(p, q) (eq. 22)
    and their ratio (NaN where J_bound is not finite), and the number of runs whose state
    diverged (NaN or inf, possible on the nonlinear plant; the error statistics then are
    NaN)."""
    from scipy import stats

    from .steady import steady_trace

    rows = []
    late = time >= settle_time - 1e-9
    for name, pr in policies.items():
        runs = pr.cost.shape[0]
        mean = float(np.mean(pr.cost))
        if runs > 1:
            half = float(stats.t.ppf(0.975, runs - 1) * np.std(pr.cost, ddof=1) / math.sqrt(runs))
        else:
            half = float("nan")
        steady = steady_trace(time, pr.trace_cov, settle_time)
        bound = float(pr.J_bound)
        rows.append(dict(
            policy=name, p=pr.p, q=pr.q,
            rms_error=float(np.sqrt(np.mean(pr.error ** 2))),
            rms_error_settled=float(np.sqrt(np.mean(pr.error[:, late] ** 2))) if late.any() else float("nan"),
            cost_mean=mean, cost_ci95=(mean - half, mean + half),
            trace_cov_ss=steady["mean"], trace_cov_ss_se=steady["se"],
            settled=steady["settled"], steady_window=steady["window"],
            J_bound=pr.J_bound,
            ratio_to_bound=(steady["mean"] / bound if np.isfinite(bound) and bound != 0
                            else float("nan")),
            diverged_runs=int(np.sum(~np.all(np.isfinite(pr.error), axis=1))),
        ))
    return rows
