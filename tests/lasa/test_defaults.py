"""``geods reproduce tables=[lasa_defaults]``: the table it writes, its refusal of unknown shapes, and one
shape end to end with the default options (the grid check of the trained and deployed flow)."""

from __future__ import annotations

import csv

import pytest

from geods_cli.lasa.defaults import COLUMNS, check_shape, write_table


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


def test_unknown_shape_is_refused_in_one_line():
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError
    from geods_cli.tables.schema import ReproduceConfig, check_reproduce

    cfg = typed(ReproduceConfig, compose("reproduce", ["tables=[lasa_defaults]", "lasa_defaults.shapes=[Angle,Triangle]"]))
    with pytest.raises(ConfigError, match=r"lasa_defaults.shapes: unknown shape\(s\) Triangle; choose from Angle"):
        check_reproduce(cfg)


@pytest.mark.slow
def test_one_shape_with_defaults_reaches_from_every_grid_start_deployed(workdir):
    row = check_shape("Angle", 0)
    assert row["check_reached_deployed"] == 1.0 and row["check_diverged_deployed"] == 0
    assert row["check_reached_deployed"] >= row["check_reached"] > 0
