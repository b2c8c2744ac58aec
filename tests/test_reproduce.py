"""`make reproduce-tables PROFILE=quick` and the quick LASA benchmark end to end (slow: minutes).

GEODS_TEST_N_JOBS sets the joblib workers (default 2, the Makefile's default)."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest

from geods_cli.compose import compose
from geods_cli.config import typed
from geods_cli.commands import COMMANDS
from geods_cli.tables.builders import EVAL_COLUMNS

pytestmark = pytest.mark.slow
N_JOBS = os.environ.get("GEODS_TEST_N_JOBS", "2")


def _run(command: str, tmp: Path, *extra: str) -> Path:
    schema, task = COMMANDS[command]
    overrides = ["profile=quick", f"jobs_dir={tmp / 'jobs'}", f"data_root={tmp / 'datasets'}",
                 f"sweep.n_jobs={N_JOBS}", *extra]
    return task(typed(schema, compose(command, overrides)))


def test_reproduce_quick_profile_end_to_end(tmp_path, workdir):
    out = _run("reproduce", tmp_path, f"out_dir={tmp_path / 'tables1'}")
    for name in ("evaluation", "training", "ablation"):
        for ext in ("md", "tex", "csv"):
            assert (out / f"{name}.{ext}").stat().st_size > 0
    for fig in ("evaluation_dtwd", "evaluation_rmse", "ablation"):
        assert (out / "figures" / f"{fig}.png").is_file()
    rows = list(csv.DictReader((out / "evaluation.csv").open()))
    assert list(rows[0]) == EVAL_COLUMNS and len(rows) == 2 * 4 * 3 * 2
    assert all(r["mean"] != "" for r in rows)
    m = json.loads((out / "metrics.json").read_text())
    assert m["jobs"] == 2 * 4 * 2 + 4 and m["jobs_failed"] == 0 and m["profile"] == "quick"
    assert m["ef_time_ratio_first_order"] > 0
    # the obstacle suite (a default table): its scenario table, over a tiny learned arm2 field
    assert "arm2_direct" in (out / "obstacles_scenarios.md").read_text() and Path(m["obstacles_run"]).is_dir()
    # a second reproduction reuses every job: same numbers, no new training
    trains = sorted((tmp_path / "jobs").rglob("train/metrics.json"))
    out2 = _run("reproduce", tmp_path, f"out_dir={tmp_path / 'tables2'}", "tables=[evaluation]",
                f"docs_dir={tmp_path / 'docs'}")
    assert sorted((tmp_path / "jobs").rglob("train/metrics.json")) == trains
    assert (out2 / "evaluation.csv").read_text() == (out / "evaluation.csv").read_text()
    # docs_dir: the results page of the table built, with its header and the run's table
    page = (tmp_path / "docs" / "evaluation.md").read_text()
    assert page.startswith("<!-- written by: geods ") and "# Evaluation results" in page
    assert (out2 / "evaluation.md").read_text().strip().splitlines()[0] in page
    assert (tmp_path / "docs" / "evaluation" / "evaluation_dtwd.png").is_file()
    assert not (tmp_path / "docs" / "training.md").exists()


def test_lasa_quick_profile_end_to_end(tmp_path, workdir):
    out = _run("lasa", tmp_path, f"out_dir={tmp_path / 'lasa'}")
    rows = list(csv.DictReader((out / "lasa.csv").open()))
    shapes = {r["shape"] for r in rows}
    assert shapes == {"Angle", "Sshape", "summary"}
    stab = [r for r in rows if r["shape"] != "summary" and r["metric"] == "dtwd"]
    assert all(r["stability_starts"] == "16" for r in stab)
    for shape in ("Angle", "Sshape"):
        assert (out / "figures" / "lasa" / f"{shape}.png").is_file()
    for method in ("second_order", "second_order_dd", "first_order_sf"):
        assert (out / "figures" / "lasa" / f"overview_{method}.png").is_file()
    methods = ("euclideanizing_flow", "first_order", "second_order", "latent_first_order", "first_order_sf",
               "second_order_dd")
    assert {r["method"] for r in stab} == set(methods)
    m = json.loads((out / "metrics.json").read_text())
    assert m["jobs"] == 8 and m["jobs_failed"] == 0  # the deployment columns train nothing
    assert sum(m[f"lasa_{k}_dtwd_wins"] for k in methods) == pytest.approx(2)
    assert len(list((tmp_path / "jobs").rglob("deployed-*/metrics.json"))) == 4  # 2 shapes x 2 deployments
    # same paths, never slower: the speed floor fails on no more starts than the trained first order
    assert m["lasa_first_order_sf_unstable_starts"] <= m["lasa_first_order_unstable_starts"]
    # the follow-up (the quick profile: every method, 60 s): a count per method, never above the 20-s one
    for k in methods:
        assert 0 <= m[f"lasa_{k}_unstable_starts_at_60s"] <= m[f"lasa_{k}_unstable_starts"]
    assert all(r["stability_followup_horizon"] == "60.0" for r in stab)


@pytest.mark.slow
def test_lasa_defaults_and_obstacles_tables_write_their_pages(tmp_path, workdir):
    """tables=[lasa_defaults, obstacles]: the two command tables run through geods reproduce, each
    page written by it, naming it."""
    out = _run("reproduce", tmp_path, f"out_dir={tmp_path / 'tables'}", "tables=[lasa_defaults,obstacles]",
               f"docs_dir={tmp_path / 'docs'}")
    rows = list(csv.DictReader((out / "lasa_defaults" / "lasa_defaults.csv").open()))
    assert [r["shape"] for r in rows] == ["Angle"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["lasa_defaults_shapes"] == 1 and m["jobs"] == 0
    for page, title in (("lasa_defaults", "# LASA with default options results"), ("obstacles", "# Obstacles results")):
        text = (tmp_path / "docs" / f"{page}.md").read_text()
        assert text.startswith("<!-- written by: geods reproduce") and title in text


@pytest.mark.slow
def test_robot_table_quick_profile_end_to_end(tmp_path, workdir):
    """tables=[robot], profile=quick: two tiny Franka models trained (the second from the first),
    each controller simulated in each quick scenario, the table and its page written by geods reproduce."""
    out = _run("reproduce", tmp_path, f"out_dir={tmp_path / 'tables'}", "tables=[robot]", f"docs_dir={tmp_path / 'docs'}")
    rows = list(csv.DictReader((out / "robot.csv").open()))
    assert [r["controller"] for r in rows] == ["operational_space", "qp_ik", "qp_id"]
    assert all(r["n_runs"] == "1" and r["n_demos"] == "3" for r in rows)
    assert len(list(csv.DictReader((out / "robot_scenarios.csv").open()))) == 3  # the obstacle runs
    m = json.loads((out / "metrics.json").read_text())
    sims = json.loads(m["robot_simulate_runs"])
    assert m["jobs"] == 0 and len(sims) == 6 and all(Path(s).is_dir() for s in sims)
    assert len(list((workdir / "runs" / "train").iterdir())) == 2
    second = json.loads((Path(sims[2]) / "metrics.json").read_text())
    assert second["controller"] == "qp_id" and second["directional_run"] == json.loads(
        (Path(sims[0]) / "metrics.json").read_text())["train_run"]
    page = (tmp_path / "docs" / "robot.md").read_text()
    assert page.startswith("<!-- written by: geods reproduce") and "# Robot results" in page
