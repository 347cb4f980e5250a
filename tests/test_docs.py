"""The key documentation: docs/config-keys.md names every key of the parser's table, and
the README's key table is that file (docs/sync_readme.py)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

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
