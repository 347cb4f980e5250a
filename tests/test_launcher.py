"""The console entry point in a Python that lacks a dependency: one line, no traceback."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module", ["typer", "numba"])
def test_a_missing_dependency_is_one_line_naming_it(module, tmp_path):
    # the module blocked in this child as if it were not installed (None in sys.modules
    # makes `import module` raise ModuleNotFoundError); numba is imported only when a
    # slice is computed, so that case goes through the CLI's own error mapping
    code = (f"import sys; sys.modules[{module!r}] = None; "
            "from securetrack_cli.__main__ import main; "
            "sys.exit(main(['sweep', 'c.yaml', '-q', '--no-cache', '-j', '1']))")
    (tmp_path / "c.yaml").write_text("name: c\nwait: [0]\nalpha: [0.5]\n"
                                     "grid: {p: [0.5], q: [0.5]}\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                          "MPLBACKEND": "Agg"})
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and f"the package '{module}'" in lines[0], proc.stderr
    assert "pip install ." in lines[0] and "Traceback" not in proc.stderr


def test_the_console_script_is_the_launcher():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'securetrack = "securetrack_cli.__main__:main"' in text


def test_ctrl_c_inside_compiled_code_is_an_interrupt():
    """A KeyboardInterrupt that arrives inside a compiled call surfaces as CPython's
    SystemError ('returned a result with an exception set') caused by it: the command
    wrapper treats it as Ctrl-C (exit 130), any other SystemError as what it is."""
    import pytest

    from securetrack_cli.cli.console import Interrupted, interruptible

    def compiled_call_interrupted():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc

    def other():
        raise SystemError("something else")

    with pytest.raises(Interrupted):
        interruptible()(compiled_call_interrupted)()
    with pytest.raises(SystemError):
        interruptible()(other)()
