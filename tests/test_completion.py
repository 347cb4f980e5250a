"""Shell completion (typer's --show-completion / --install-completion): the bash script it
prints is valid bash, and sourced in a real bash it completes commands, options and the
fixed values of --policy, --plant and --format."""
from __future__ import annotations

import shlex
import shutil
import subprocess

import pytest

from clikit import console_script, env, run, run_process

BASH = shutil.which("bash")
#: typer finds the user's shell among the process's ancestors (shellingham) and then takes
#: --show-completion as a flag; a test run has no shell ancestor when started detached, so
#: the shell is named on the command line instead (typer's own switch for its tests)
NAMED_SHELL = {"_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"}


def test_show_completion_bash_in_process(capsys, monkeypatch):
    monkeypatch.setenv("SHELL", "/bin/bash")
    for name, value in NAMED_SHELL.items():
        monkeypatch.setenv(name, value)
    rc, script, err = run(capsys, "--show-completion", "bash")
    assert rc == 0, err
    assert "complete -o default -F _securetrack_completion securetrack" in script
    assert "_SECURETRACK_COMPLETE=complete_bash" in script


def test_help_lists_the_completion_options(capsys):
    rc, out, err = run(capsys, "--help")
    assert rc == 0, err
    assert "--install-completion" in out and "--show-completion" in out


def _complete(words: list[str]) -> list[str]:
    """Source the printed bash script in bash and run its completion function on ``words``
    (the last one being completed), as bash does on <Tab>."""
    command = " ".join(shlex.quote(c) for c in console_script())
    e = env()
    e["SHELL"] = BASH
    rc, script, err = run_process("--show-completion", "bash", console=True,
                                  extra_env={"SHELL": BASH, **NAMED_SHELL}, timeout=120)
    assert rc == 0, err
    check = subprocess.run([BASH, "-n"], input=script, capture_output=True, text=True)
    assert check.returncode == 0, check.stderr  # valid bash syntax
    program = (script + "\nCOMP_WORDS=(" + " ".join(shlex.quote(w) for w in words) + ")\n"
               f"COMP_CWORD={len(words) - 1}\n"
               f"_securetrack_completion {command}\n"
               'printf "%s\\n" "${COMPREPLY[@]}"\n')
    proc = subprocess.run([BASH, "-c", program], env=e, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return [line for line in proc.stdout.splitlines() if line]


@pytest.mark.skipif(BASH is None, reason="needs bash")
@pytest.mark.parametrize("words, want", [
    (["securetrack", "sim"], ["simulate"]),
    (["securetrack", "s"], ["sweep", "simulate", "show", "schema", "study", "stealth"]),
    (["securetrack", "simulate", "--pol"], ["--policy"]),
    (["securetrack", "simulate", "--policy", ""], ["optimal", "gps", "camera", "periodic",
                                                   "adaptive", "robust", "game"]),
    (["securetrack", "simulate", "--plant", "n"], ["nonlinear"]),
    (["securetrack", "plot", "x.h5", "--format", "p"], ["png", "pdf"]),
])
def test_bash_completes(words, want):
    assert sorted(_complete(words)) == sorted(want)
