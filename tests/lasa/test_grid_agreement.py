"""``geods reproduce tables=[grid_check]``: the comparison with the reference reports an injected
disagreement, an unknown shape is refused in one line, and the quick profile end to end on one
shape (tiny trainings, a short horizon), its rerun reusing the cached trainings and checks."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from geods_cli.lasa.grid_agreement import (CASE_COLUMNS, CHECKS, FORMS, SHAPE_COLUMNS, FormChecks, disagreements,
                                           write_table)

SETTINGS = {"grid": 2, "margin": 0.3, "tol": 0.01, "horizon": 20.0, "dt": 0.01}


def _checks(shape, form, new_flip=(), fixed_flip=()):
    ref = np.array([False, False, True, False])
    failed = {"reference": ref, "new": ref.copy(), "fixed": ref.copy()}
    for i in new_flip:
        failed["new"][i] = ~failed["new"][i]
    for i in fixed_flip:
        failed["fixed"][i] = ~failed["fixed"][i]
    dist = {c: np.where(failed[c], 0.5, 0.001) for c in CHECKS}
    starts = np.arange(8, dtype=float).reshape(4, 2)
    return FormChecks(shape, form, starts, 0.01, failed, dist, {"new": 0.5, "reference": 2.0, "fixed": 10.0})


def test_an_injected_disagreement_is_reported_with_shape_form_and_start(tmp_path):
    results = [_checks("Angle", FORMS[0], new_flip=[1]), _checks("Angle", FORMS[1]),
               _checks("Angle", FORMS[2], fixed_flip=[2, 3]), _checks("Sshape", FORMS[0], fixed_flip=[0])]
    cases = disagreements(results[2], "fixed")
    assert [(c["start"], c["verdict"], c["reference_verdict"]) for c in cases] == [(2, "reached", "failed"),
                                                                                    (3, "failed", "reached")]
    assert cases[0]["distance"] == 0.001 and cases[0]["reference_distance"] == 0.5 and cases[0]["x0"] == 4.0
    assert disagreements(results[1], "new") == []
    out = write_table(results, tmp_path, SETTINGS, 1e-4, 1e-7)
    md = (out / "grid_check.md").read_text()
    assert md.startswith("On 2 shapes × 3 forms (16 grid starts), the new check's verdict differs from the "
                         "reference's at 1 starts, the fixed-step check's at 3.")
    assert "| Angle | first_order | 1 | (2, 3) | failed | reached | 0.5 | 0.001 | 0.01 |" in md
    assert "| Angle | second_order_deployed | 3 | (6, 7) | failed | reached |" in md
    rows = list(csv.DictReader((out / "grid_check_shapes.csv").open()))
    assert list(rows[0]) == list(SHAPE_COLUMNS) and len(rows) == 4
    assert [(r["shape"], r["new_vs_reference"], r["fixed_vs_reference"]) for r in rows] == [
        ("Angle", "1", "0"), ("Angle", "0", "0"), ("Angle", "0", "2"), ("Sshape", "0", "1")]
    summary = {r["form"]: r for r in csv.DictReader((out / "grid_check.csv").open())}
    assert summary["first_order"]["shapes"] == "2" and summary["first_order"]["starts"] == "8"
    assert summary["first_order"]["new_vs_reference"] == "1" and summary["first_order"]["fixed_vs_reference"] == "1"
    assert float(summary["first_order"]["ratio_fixed_new"]) == 20.0 and float(summary["first_order"]["total_fixed"]) == 20.0
    assert len(list(csv.DictReader((out / "grid_check_disagreements.csv").open()))) == 4
    assert list(next(csv.reader((out / "grid_check_disagreements.csv").open()))) == list(CASE_COLUMNS)


def test_reference_starts_finished_at_the_fixed_step_are_named(tmp_path):
    from dataclasses import replace

    results = [_checks("Angle", f) for f in FORMS]
    results[2] = replace(results[2], reference_fixed_step=2, reference_fixed_step_from=1.5)
    md = (write_table(results, tmp_path, SETTINGS, 1e-4, 1e-7) / "grid_check.md").read_text()
    assert ("second order, deployed (directional dissipation): 2 of 4 starts (Angle 2), from t = 1.5 s on." in md)
    assert "ran out of steps" not in (write_table(results[:2], tmp_path, SETTINGS, 1e-4, 1e-7) / "grid_check.md").read_text()


def test_no_disagreement_says_so(tmp_path):
    md = (write_table([_checks("Angle", f) for f in FORMS], tmp_path, SETTINGS, 1e-4, 1e-7) / "grid_check.md").read_text()
    assert "at 0 starts, the fixed-step check's at 0." in md
    assert "None: every verdict of the new check is the reference's." in md
    assert "None: every verdict of the fixed-step check is the reference's." in md


def test_unknown_shape_is_refused_in_one_line():
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError
    from geods_cli.tables.schema import ReproduceConfig, check_reproduce

    cfg = typed(ReproduceConfig, compose("reproduce", ["tables=[grid_check]", "grid_check.shapes=[Angle,Triangle]"]))
    with pytest.raises(ConfigError, match=r"^grid_check.shapes: unknown shape\(s\) Triangle; choose from Angle") as err:
        check_reproduce(cfg)
    assert "\n" not in str(err.value)


def test_settings_left_null_are_the_lasa_protocols():
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.lasa.grid_agreement import check_settings
    from geods_cli.tables.schema import ReproduceConfig

    cfg = typed(ReproduceConfig, compose("reproduce", ["grid_check.horizon=50", "grid_check.dt=null"]))
    s = check_settings(cfg.grid_check, cfg.lasa.stability)
    assert s == {"grid": 10, "margin": 0.3, "tol": 0.01, "horizon": 50.0, "dt": cfg.lasa.stability.dt}
    assert "grid_check" not in cfg.tables and cfg.grid_check.reference_accuracy == 1e-7  # not a default table


def test_quick_profile_end_to_end_and_rerun_reuses_the_cache(tmp_path, workdir):
    from geods_cli.compose import compose
    from geods_cli.config import typed
    from geods_cli.reproduce import run_reproduce
    from geods_cli.tables.schema import ReproduceConfig

    def run(name):
        return run_reproduce(typed(ReproduceConfig, compose("reproduce", [
            "profile=quick", "tables=[grid_check]", f"jobs_dir={tmp_path / 'jobs'}", f"out_dir={tmp_path / name}",
            f"docs_dir={tmp_path / 'docs'}", "grid_check.shapes=[Angle]", "grid_check.grid=3",
            'grid_check.train=["train.max_epochs=15","data.n_points=60"]', "grid_check.horizon=5",
            "grid_check.reference_certified=[second_order_deployed]"])))

    out = run("first")
    rows = list(csv.DictReader((out / "grid_check" / "grid_check_shapes.csv").open()))
    assert [(r["shape"], r["form"], r["starts"]) for r in rows] == [("Angle", f, "9") for f in FORMS]
    m = json.loads((out / "metrics.json").read_text())
    assert m["grid_check_shapes"] == 1 and "grid_check_new_vs_reference" in m
    page = (tmp_path / "docs" / "grid_check.md").read_text()
    assert page.startswith("<!-- written by: geods reproduce") and "Machine: " in page and "Date: " in page
    assert "## The reference" in page and "1e-07 × the threshold" in page and "Except for the second order" in page
    trained = sorted((tmp_path / "jobs" / "grid_check" / "Angle").glob("*_order-*"))
    assert [p.name.split("-")[0] for p in trained] == ["first_order", "second_order"]
    checks = sorted((tmp_path / "jobs" / "grid_check" / "Angle").glob("checks-*/*.npz"))
    assert [p.stem for p in checks] == ["first_order", "first_order_deployed", "second_order_deployed_certified"]
    stamps = [p.stat().st_mtime_ns for p in (*trained, *checks)]
    again = run("second")
    assert [p.stat().st_mtime_ns for p in (*trained, *checks)] == stamps  # nothing retrained nor rechecked
    assert list(csv.DictReader((again / "grid_check" / "grid_check_shapes.csv").open())) == rows
