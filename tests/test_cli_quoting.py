"""A dataset path that Hydra's override grammar cannot read unquoted: the one-line error says how
to quote it, and the quoted form works."""

from __future__ import annotations

import re

import numpy as np
from typer.testing import CliRunner

from geods_cli.cli import app

runner = CliRunner()


def _error_line(res) -> str:
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("geods ")]
    assert len(lines) == 1, res.stderr
    return lines[0]


def _suggested(line: str) -> str:
    """The argument the error line suggests, without its shell quotes."""
    return re.search(r"inside the argument: '([^']+)'$", line).group(1)


def test_a_path_the_grammar_refuses_is_answered_with_its_quoted_form(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    folder = tmp_path / "my demos (1)"
    folder.mkdir()
    t = (np.arange(40) * 0.01).tolist()
    for k in range(2):
        rows = "".join(f"{ti!r},{np.cos(ti + k).item()!r},{np.sin(ti).item()!r}\n" for ti in t)
        (folder / f"d{k}.csv").write_text("t,x1,x2\n" + rows)
    line = _error_line(runner.invoke(app, ["train", "dataset=~/my demos (1)"]))
    assert line.startswith("geods train: error: bad arguments for geods train: ")
    assert _suggested(line) == 'dataset="~/my demos (1)"'
    res = runner.invoke(app, ["config", "train", _suggested(line)])  # the quoted form reads
    assert res.exit_code == 0 and "dataset: ~/my demos (1)" in res.stdout, res.stdout
    from geods_cli.data import resolve_dataset

    assert len(resolve_dataset("~/my demos (1)")) == 2  # ~ expanded


def test_a_value_the_shell_split_at_a_space_is_joined_back():
    line = _error_line(runner.invoke(app, ["train", "seed=1", "dataset=my", "demos/folder"]))
    assert "missing EQUAL" in line and _suggested(line) == 'dataset="my demos/folder"'
    line = _error_line(runner.invoke(app, ["train", "nokey"]))
    assert "inside the argument" not in line  # nothing to quote: Hydra's own message
