"""securetrack: secure reference tracking for a resource-constrained UAV.

Optimal GPS/camera sensor selection under GPS denial of service, after Katewa,
Anguluri, Ganlath and Pasqualetti, "Secure Reference-Tracking with
Resource-Constrained UAVs" (the paper, ``shared/paper.md``).

The Python API (see :mod:`securetrack_cli.api` and the README's "Python API")::

    import securetrack_cli as st
    scenario = st.load_scenario("configs/quick.yaml")      # or a dict, or None (the paper's)
    st.j_est(0.0, 1.0, alpha=0.2, wait=0)                   # J at one policy (eq. 22)
    st.gradient(0.3, 0.6, alpha=0.4, wait=0)                # Gradient(J, dp, dq, dalpha)
    J = st.j_est_grid(p, q, alpha=0.2, wait=0, scenario=scenario)
    sweep = st.run_sweep(scenario)                          # what `securetrack sweep` writes
    sim = st.run_simulation(scenario, policies=["optimal", "gps"], alpha=0.2, wait=0)
    opt = st.run_optimize(scenario)                         # what `securetrack optimize` writes
    st.save(sweep, "out.h5"); st.read_sweep("out.h5")

The package is a house of rooms (``docs/architecture.md``): the numerical core
(``model``, ``bound``, ``policy``, ``simulation``) takes arrays and does no I/O;
``scenario`` reads scenario files; ``workflows`` check, compute and cache; ``store`` owns
HDF5 and the cache; ``plots`` draws; ``api`` is the notebook edge and ``cli`` the
command-line one. Names are imported on first use, so ``import securetrack_cli`` (and the
CLI) stays fast.
"""
from importlib import import_module

from .version import __version__

#: public name -> module that defines it (imported lazily, PEP 562)
_EXPORTS = {
    "load_scenario": "api", "j_est": "api", "j_est_grid": "api", "optimum": "api",
    "grid_optimum": "api",
    "run_sweep": "api", "run_simulation": "api", "save": "api", "read_sweep": "api",
    "read_simulate": "api", "read_optimize": "api", "summarize": "api", "parse_policy": "api",
    "Scenario": "scenario.scenario", "SweepData": "data.sweep", "SimulateData": "data.simulate",
    "OptimizeData": "data.optimize", "RobustData": "data.optimize", "DetectData": "data.detect",
    "PolicyRun": "data.simulate", "read_detect": "api",
    "System": "model.system", "Sensor": "model.system", "Attack": "model.system",
    "Plant": "model.system", "j_est_policies": "api", "run_optimize": "api",
    "ResultFile": "data.provenance", "UserError": "errors",
    "EstimationProblem": "model.system", "QuadrotorParams": "model.quadrotor",
    "linear_model": "model.quadrotor", "run_detect": "api",
    "gradient": "api", "gradient_policy": "api", "Gradient": "bound.gradient",
    "PolicyGradient": "bound.gradient",
    "run_study": "api", "read_study": "api", "StudyData": "data.study",
    "run_game": "api", "read_game": "api", "GameData": "data.game",
    "stealthy_reach": "api", "read_stealth": "api", "StealthData": "data.stealth",
    "ReachLimited": "data.optimize",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'securetrack_cli' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
