#!/usr/bin/env python3
"""Copy docs/config-keys.md into README.md between its two markers.

    python docs/sync_readme.py          # rewrite README.md
    python docs/sync_readme.py --check  # exit 1 if README.md is out of date

tests/test_docs.py runs the check, so the README's key table cannot drift from the file.
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- the table below is docs/config-keys.md -->"
END = "<!-- end of docs/config-keys.md -->"


def synced(readme: str, keys: str) -> str:
    """README text with the block between the markers replaced by ``keys``."""
    start = readme.index(BEGIN) + len(BEGIN)
    stop = readme.index(END, start)
    lines = keys.strip("\n").splitlines()
    if lines and lines[0].startswith("#"):  # the file's own title: the README has its own
        lines = lines[1:]
    body = "\n".join(lines).strip("\n")
    return readme[:start] + "\n" + body + "\n" + readme[stop:]


def main(argv: list[str]) -> int:
    readme_path = ROOT / "README.md"
    readme = readme_path.read_text(encoding="utf-8")
    keys = (ROOT / "docs" / "config-keys.md").read_text(encoding="utf-8")
    new = synced(readme, keys)
    if "--check" in argv:
        if new != readme:
            print("README.md is out of date: run python docs/sync_readme.py", file=sys.stderr)
            return 1
        return 0
    if new != readme:
        readme_path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
