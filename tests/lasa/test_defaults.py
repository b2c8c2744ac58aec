"""``python -m geods_cli.lasa.defaults``: the table it writes, its refusal of unknown shapes, and one
shape end to end with the default options (the grid check of the trained and deployed flow)."""

from __future__ import annotations

import csv

import pytest

from geods_cli.lasa.defaults import COLUMNS, check_shape, main, write_table


def _row(shape, plain, deployed):
    return {"shape": shape, "dtwd": 12.5, "check_reached": plain, "check_reached_deployed": deployed,
            "check_diverged": 0, "check_diverged_deployed": 0, "epochs": 300, "train_seconds": 4.2}


def test_table_counts_the_shapes_every_start_reaches(tmp_path):
    out = write_table([_row("Angle", 1.0, 1.0), _row("GShape", 0.08, 1.0), _row("Zshape", 0.5, 0.97)], tmp_path)
    md = (out / "lasa_defaults.md").read_text()
    assert md.startswith("Every grid start reaches x* on 2 of 3 shapes with the deployed first order, on 1 with")
    assert "| GShape | 12.5 | 8% | 100% |" in md and "| Zshape | 12.5 | 50% | 97% |" in md
    rows = list(csv.DictReader((out / "lasa_defaults.csv").open()))
    assert [r["shape"] for r in rows] == ["Angle", "GShape", "Zshape"] and list(rows[0]) == list(COLUMNS)
    assert "8\\%" in (out / "lasa_defaults.tex").read_text()


def test_unknown_shape_is_refused_in_one_line(capsys, tmp_path):
    assert main(["--shapes", "Angle", "Triangle", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown shape(s) Triangle" in err
    assert not (tmp_path / "t").exists()


@pytest.mark.slow
def test_one_shape_with_defaults_reaches_from_every_grid_start_deployed(workdir):
    row = check_shape("Angle", 0)
    assert row["check_reached_deployed"] == 1.0 and row["check_diverged_deployed"] == 0
    assert row["check_reached_deployed"] >= row["check_reached"] > 0
