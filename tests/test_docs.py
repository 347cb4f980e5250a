"""The documentation: docs/config-keys.md names every key of the parser's table and tells
editors where the schema is; every link of the README, the changelog and docs/*.md leads
somewhere; their Python examples and the shell blocks of the README's own scenario and of
docs/own-scenario.md run as written."""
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


def test_the_editor_line_points_to_the_schema_from_configs():
    """The first line config-keys.md gives editors, written for a file in configs/."""
    text = (ROOT / "docs" / "config-keys.md").read_text(encoding="utf-8")
    lines = re.findall(r"^# yaml-language-server: \$schema=(\S+)$", text, flags=re.M)
    assert len(lines) == 1
    schema = (ROOT / "docs" / "scenario.schema.json").resolve()
    assert (ROOT / "configs" / lines[0]).resolve() == schema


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


def _section(page: Path, heading: str) -> str:
    """The text of ``page`` under ``## heading``, up to the next heading of that level."""
    text = page.read_text(encoding="utf-8")
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


@pytest.mark.slow
def test_the_optimize_page_python_example_finds_the_camera_alone(isolated, capsys):
    """docs/optimize.md "From Python" (the README's Python API example runs in
    tests/test_api.py): at D = 0, alpha = 0.75 the optimum is the camera alone, whose bound is
    the Riccati equation of one Kalman filter on the camera (scipy's solve_discrete_are)."""
    import numpy as np
    import scipy.linalg

    from securetrack_cli.model.system import EstimationProblem

    blocks = _python_blocks(_section(ROOT / "docs" / "optimize.md", "From Python"))
    assert len(blocks) == 1
    _run_blocks(blocks, isolated)
    numbers = [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?",
                                            capsys.readouterr().out)]
    paper = EstimationProblem.paper()
    dare = scipy.linalg.solve_discrete_are(paper.a.T, paper.c.T, paper.w, paper.v_camera)
    assert numbers[:4] == [0.0, 1.0, 0.0, 1.0]  # P* = [[0, 1], [0, 1]]
    assert numbers[4] == pytest.approx(np.trace(dare), rel=1e-8)
    assert numbers[5] == 2  # the regime code of the camera alone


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


@pytest.mark.slow
def test_the_readme_own_scenario_runs_as_written(isolated):
    """The README's "Your own scenario" from an empty directory: the paper's physics with a
    camera of noise 9 I. At D = 0 the camera alone is one Kalman filter (its bound is
    scipy's solve_discrete_are), and the optimum at alpha = 0.2 stays the GPS alone."""
    import os

    import numpy as np
    import scipy.linalg

    from securetrack_cli.model.system import EstimationProblem

    blocks = _bash_blocks(_section(ROOT / "README.md", "Your own scenario"))
    assert len(blocks) == 1
    env = dict(os.environ, PATH=str(Path(sys.executable).parent) + os.pathsep
               + os.environ.get("PATH", ""), MPLBACKEND="Agg",
               SECURETRACK_CACHE_DIR=str(isolated / ".cache"))
    proc = subprocess.run(["bash", "-e", "-c", blocks[0]], cwd=isolated, env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "noisy-camera.yaml: ok" in proc.stdout
    assert (isolated / "results" / "noisy-camera.h5").is_file()
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()
            if line.split()[:1] in (["optimal"], ["gps"], ["camera"])}
    paper = EstimationProblem.paper()
    v_camera = 9.0 * np.eye(len(paper.a))
    dare = scipy.linalg.solve_discrete_are(paper.a.T, paper.c.T, paper.w, v_camera)
    assert float(rows["camera"][-1]) == round(float(np.trace(dare)), 3)
    assert rows["optimal"][1:3] == ["0.00", "1.00"]  # p* = 0, q* = 1: the GPS alone
