"""securetrack: secure reference tracking for a resource-constrained UAV.

Optimal GPS/camera sensor selection under GPS denial of service, after Katewa,
Anguluri, Ganlath and Pasqualetti, "Secure Reference-Tracking with
Resource-Constrained UAVs" (the paper, ``shared/paper.md``).

The numerical core (``model``, ``chain``, ``bound``, ``control``) is pure numpy/scipy
and does no I/O; ``sweep``/``simulate`` orchestrate it, ``store`` owns HDF5 and the
cache, ``plots`` draws, ``cli`` is the thin command-line edge.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("securetrack")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

from .bound import EstimationProblem, j_est, j_est_grid, optimum  # noqa: E402
from .model import QuadrotorParams, linear_model  # noqa: E402

__all__ = [
    "__version__",
    "EstimationProblem",
    "QuadrotorParams",
    "j_est",
    "j_est_grid",
    "linear_model",
    "optimum",
]
