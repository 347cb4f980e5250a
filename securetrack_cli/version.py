"""The installed version of securetrack (from the package metadata)."""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("securetrack")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"
