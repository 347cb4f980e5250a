"""The key documentation: docs/config-keys.md names every key of the parser's table, and
the README's key table is that file (docs/sync_readme.py); every link of the README, the
changelog and docs/*.md leads somewhere, and their Python examples run."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from securetrack_cli.scenario import keys

ROOT = Path(__file__).parents[1]


def _leaf_paths(key: keys.Key, path: str = ""):
    for name, child in key.children.items():
        sub = f"{path}.{name}" if path else name
        if child.kind == "section":
            yield from _leaf_paths(child, sub)
        elif child.kind == "list" and child.item is not None and child.item.kind == "section":
            yield sub
            yield from _leaf_paths(child.item, sub + "[]")
        else:
            yield sub


def test_every_key_is_documented_and_no_other():
    text = (ROOT / "docs" / "config-keys.md").read_text(encoding="utf-8")
    documented = re.findall(r"^\| `([^`]+)` \|", text, flags=re.M)
    assert sorted(documented) == sorted(_leaf_paths(keys.SPEC))


def test_readme_key_table_is_config_keys_md():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "sync_readme.py"), "--check"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "| `attack.correlation` |" in readme and "| `sensors[].jam` |" in readme
    assert "# yaml-language-server: $schema=" in readme


# --------------------------------------------------------------------------- the pages

PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]


def _prose(text: str) -> str:
    """The text without its fenced code blocks (links there are code, not links)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)


def _anchors(text: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces -."""
    return {re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
            for m in re.finditer(r"^#+ (.+)$", _prose(text), flags=re.M)}


def test_every_relative_link_and_anchor_exists():
    bad = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", _prose(page.read_text(encoding="utf-8"))):
            if re.match(r"[a-z]+:", target):
                continue  # https:, mailto:
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}: no such file")
            elif anchor and anchor not in _anchors(file.read_text(encoding="utf-8")):
                bad.append(f"{page.relative_to(ROOT)}: {target}: no such heading")
    assert not bad, "\n".join(bad)


def test_the_readme_links_every_docs_page_and_the_changelog():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Documentation\n", 1)[1].split("\n## ", 1)[0]
    for page in [*sorted((ROOT / "docs").glob("*.md")), ROOT / "CHANGELOG.md"]:
        assert f"]({page.relative_to(ROOT).as_posix()})" in section, page.name


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _run_blocks(blocks, here: Path):
    """Run the examples one after the other in ``here`` (the ``isolated`` directory)."""
    (here / "configs").symlink_to(ROOT / "configs")  # the examples run from the root
    namespace = {"__name__": "docs"}
    for code in blocks:
        exec(compile(code, "example", "exec"), namespace)


def test_the_api_page_examples_run(isolated, capsys):
    blocks = _python_blocks((ROOT / "docs" / "api.md").read_text(encoding="utf-8"))
    assert blocks
    _run_blocks(blocks, isolated)
    assert "24.2225" in capsys.readouterr().out  # the all-GPS J of the paper, 24.2226


@pytest.mark.slow
def test_the_readme_api_examples_run_one_after_the_other(isolated, capsys):
    """The README's second Python API block continues the first (tests/test_api.py runs the
    first alone)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = _python_blocks(section)
    assert len(blocks) >= 2
    _run_blocks(blocks, isolated)
    assert capsys.readouterr().out.strip()


def _bash_blocks(text: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
def test_the_own_scenario_page_runs_as_written(isolated):
    """docs/own-scenario.md from an empty directory: its shell blocks one after the other
    (the `securetrack` beside this Python), ending in figures named in the user's words."""
    import os

    blocks = _bash_blocks((ROOT / "docs" / "own-scenario.md").read_text(encoding="utf-8"))
    assert len(blocks) >= 6
    env = dict(os.environ, PATH=str(Path(sys.executable).parent) + os.pathsep
               + os.environ.get("PATH", ""), MPLBACKEND="Agg",
               SECURETRACK_CACHE_DIR=str(isolated / ".cache"))
    proc = subprocess.run(["bash", "-e", "-c", "\n".join(blocks)], cwd=isolated, env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "vo_camera " in proc.stdout and "RMS [m]" in proc.stdout
    assert (isolated / "rover-plots" / "trajectories.png").is_file()
