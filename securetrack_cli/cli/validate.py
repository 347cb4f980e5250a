"""``securetrack validate`` and ``securetrack schema``: a scenario file checked and resolved,
and the JSON Schema of scenario files."""
from __future__ import annotations

from pathlib import Path

import typer

from .console import interruptible, load, out
from .text import describe_scenario


@interruptible
def validate(config: Path = typer.Argument(..., help="Scenario YAML to check.")) -> None:
    """Check a scenario file and print the resolved scenario."""
    scenario = load(config)
    out.print(scenario.to_yaml(), end="", markup=False)
    for line in describe_scenario(scenario):
        out.print(f"# {line}", markup=False)
    out.print(f"# {config}: ok ({len(scenario.wait)} D x {len(scenario.alpha)} alpha x "
              f"{len(scenario.p)} p x {len(scenario.q)} q)", markup=False)


@interruptible
def schema() -> None:
    """Print the JSON Schema of scenario files (for editors: yaml-language-server)."""
    import json

    from ..scenario.keys import json_schema

    out.print(json.dumps(json_schema(), indent=2), markup=False, highlight=False)
