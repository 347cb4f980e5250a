"""``python -m securetrack_cli`` and the ``securetrack`` console script.

Imports the CLI inside :func:`main`, so a Python without the project's dependencies (the
package on the path but not installed, a venv not activated) gets one line naming the
missing package instead of a traceback.
"""
import sys

from .errors import missing_dependency


def main(argv=None) -> int:
    try:
        from .cli import main as cli_main
    except ModuleNotFoundError as exc:
        message = missing_dependency(exc)
        if message is None:
            raise
        print(message, file=sys.stderr)
        return 1
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())
