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
    code = cli_main(argv)
    _let_go()
    return code


def _let_go() -> None:
    """Before the interpreter exits (the command's files are written): the idle workers of
    its local pool killed instead of joined one by one, and the objects it made kept out
    of the interpreter's last garbage collections (numba's graphs of types and code cost
    about 0.4 s to walk at exit). Memory is the system's to reclaim."""
    import gc

    from .workflows.parallel import stop_local_pool

    stop_local_pool()
    gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
