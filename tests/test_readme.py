"""The README's commands are tests: each `geods obstacles` line of its examples, and its Franka tour
(`geods train` lines, each followed by the `geods simulate run=<it>` lines that use that run), run
as written and give the outcome their comments state (slow: minutes of training and simulation)."""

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


def readme_tour() -> list[tuple[list[str], list[tuple[list[str], str]]]]:
    """The README's Franka tour: each ``geods train …`` line of the code block holding
    ``geods simulate run=<it>`` lines, with the (arguments, comment) of those simulate lines that
    follow it (``run=<it>`` dropped: the test passes the train run)."""
    out, in_block, block = [], False, []
    for line in README.read_text().splitlines():
        if line.startswith("```"):
            if in_block and any("geods simulate run=<it>" in b for b in block):
                for b in block:
                    m = re.match(r"\s*geods (train|simulate)\s+([^#]*?)\s*(?:#\s*(.*))?$", b)
                    if m and m.group(1) == "train":
                        out.append((shlex.split(m.group(2)), []))
                    elif m and out:
                        args = [a for a in shlex.split(m.group(2)) if a != "run=<it>"]
                        out[-1][1].append((args, m.group(3) or ""))
            in_block, block = not in_block, []
            continue
        if in_block:
            block.append(line)
    return out


def test_the_readme_tour_drives_every_controller_with_claims():
    tour = readme_tour()
    controllers = {a for _, sims in tour for args, _ in sims for a in args if a.startswith("controller=")}
    assert controllers == {"controller=operational_space", "controller=qp_ik", "controller=qp_id"}
    assert all("converges on all 3" in claim and "DTWD ≤" in claim for _, sims in tour for _, claim in sims)


@pytest.mark.slow
@pytest.mark.parametrize("train,sims", readme_tour(), ids=lambda a: " ".join(a) if isinstance(a, list) and a
                         and isinstance(a[0], str) else "")
def test_readme_franka_tour_gives_its_stated_outcome(train, sims, workdir):
    """Train as written, then every simulate line on that run: all test demonstrations converge, no
    joint-limit violation, no failed approach, DTWD at or below the stated bound."""
    run = run_command("train", train)
    for args, claim in sims:
        m = json.loads((run_command("simulate", [f"run={run}", *args, "sim.progress=false"]) / "metrics.json")
                       .read_text())
        if "converges on all 3" in claim:
            assert m["n_demos"] == 3 and m["converged"] == 1.0 and m["approach_failed"] == 0, (args, m)
        if "no limit violation" in claim:
            assert m["limit_violations"] == 0, (args, m)
        bound = re.search(r"DTWD ≤ ([0-9.]+)", claim)
        if bound:
            assert m["dtwd"] <= float(bound.group(1)), (args, m)
