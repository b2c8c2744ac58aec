"""The README's commands are tests: each `geods obstacles` line of its examples runs as written and
gives the outcome its comment states (slow: minutes of rollouts)."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from geods_cli.commands import run_command

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_commands(command: str) -> list[tuple[list[str], str]]:
    """(arguments, comment) of every ``geods <command> …`` line in the README's code blocks that
    needs no placeholder (``<…>``)."""
    out, in_block = [], False
    for line in README.read_text().splitlines():
        if line.startswith("```"):
            in_block = not in_block
            continue
        m = re.match(rf"\s*geods {command}\s+([^#]*?)\s*(?:#\s*(.*))?$", line) if in_block else None
        if m and "<" not in m.group(1):
            out.append((shlex.split(m.group(1)), m.group(2) or ""))
    return out


def test_the_readme_has_obstacle_commands_with_claims():
    found = readme_commands("obstacles")
    assert len(found) >= 3 and all("none enters" in claim for _, claim in found)


@pytest.mark.slow
@pytest.mark.parametrize("args,claim", readme_commands("obstacles"), ids=lambda a: " ".join(a) if isinstance(a, list) else "")
def test_readme_obstacle_command_gives_its_stated_outcome(args, claim, workdir):
    run = run_command("obstacles", args)
    m = json.loads((run / "metrics.json").read_text())
    assert m["n_starts"] >= 30
    if "every start reaches x*" in claim:
        assert m["reached"] == 1.0, m
    if "none enters" in claim:
        assert m["penetrated"] == 0.0, m
