"""The robot table (geods_cli.tables.robot) from ``geods simulate`` run folders, and its results page."""

from __future__ import annotations

import json

import pytest


def _fake_run(folder, **metrics):
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(metrics))
    return folder


def test_robot_table(tmp_path):
    from geods_cli.tables.robot import PUBLISHED_SIM, robot_table

    base = dict(n_demos=3, converged=1.0, limit_violations=0, qp_failures=0, tick_p99_us=400.0,
                torque_saturation_ticks=0, final_error=0.005, train_run="runs/train/x")
    dirs = [
        _fake_run(tmp_path / "os", controller="operational_space", scenario="nominal", dtwd=1.0, dtwd_std=0.1,
                  tick_median_us=100.0, **base),
        _fake_run(tmp_path / "ik1", controller="qp_ik", scenario="nominal", dtwd=2.0, dtwd_std=0.2,
                  tick_median_us=250.0, **base),
        _fake_run(tmp_path / "ik2", controller="qp_ik", scenario="nominal", dtwd=3.0, dtwd_std=0.2,
                  tick_median_us=250.0, **base),
        _fake_run(tmp_path / "push", controller="qp_id", scenario="push", dtwd=2.5, push_peak_deviation=0.03,
                  push_recovery_time=0.8, push_recovered=1.0, tick_median_us=400.0, **base),
    ]
    out = robot_table(dirs, tmp_path / "table")
    md = (out / "robot.md").read_text()
    assert "Operational space" in md and "1.00 ± 0.10" in md and "2.26 ± 0.22" in md and "1.21 ± 0.07" in md
    assert "2.50 ± 0.50" in md  # two QP-IK runs: mean ± std over runs
    assert "Reactivity scenarios" in md and "push" in md
    rows = (out / "robot.csv").read_text().splitlines()
    assert rows[0].startswith("controller,order,n_runs")
    by = {r.split(",")[0]: r.split(",") for r in rows[1:]}
    assert set(by) == {"operational_space", "qp_ik", "qp_id"}
    header = rows[0].split(",")
    os_row = dict(zip(header, by["operational_space"]))
    assert float(os_row["rate_hz"]) == pytest.approx(1e4) and os_row["within_published_sim"] == "true"
    assert float(os_row["published_sim"]) == PUBLISHED_SIM["operational_space"][0]
    assert dict(zip(header, by["qp_id"]))["dtwd"] == ""  # no nominal QP-ID run: empty, not zero
    assert "\\pm" in (out / "robot.tex").read_text()
    assert (out / "robot_scenarios.csv").read_text().count("\n") == 2
    assert (out / "figures" / "robot.png").stat().st_size > 0 and (out / "figures" / "robot.pdf").is_file()


def test_robot_table_rejects_other_folders(tmp_path):
    from geods_cli.errors import RunError
    from geods_cli.tables.robot import robot_table

    with pytest.raises(RunError, match="metrics.json"):
        robot_table([tmp_path], tmp_path / "t")
    bad = _fake_run(tmp_path / "train", final_loss=1.0)
    with pytest.raises(RunError, match="not a geods simulate run"):
        robot_table([bad], tmp_path / "t")


def test_robot_results_page(tmp_path):
    from geods_cli.tables.robot import _results_page, robot_table

    run = _fake_run(tmp_path / "os", controller="operational_space", scenario="nominal", dtwd=1.0, dtwd_std=0.1,
                    tick_median_us=100.0, n_demos=3, converged=1.0, limit_violations=0, qp_failures=0,
                    tick_p99_us=400.0, torque_saturation_ticks=0, final_error=0.005, train_run="runs/train/x")
    out = robot_table([run], tmp_path / "table")
    page = _results_page(out, tmp_path / "docs", ["--simulate", str(run)]).read_text()
    assert page.startswith("<!-- written by: python -m geods_cli.tables.robot --simulate ")
    assert "# Robot results" in page and "1.00 ± 0.10" in page
    assert (tmp_path / "docs" / "robot" / "robot.png").is_file()


def test_robot_table_gives_the_distance_at_the_end_and_the_stop_cause(tmp_path):
    from geods_cli.tables.robot import robot_table

    def episodes(*ends):
        return [{"demo": f"demo_{i}", "final_error": e, "stop_cause": c, "stop_detail": ""}
                for i, (e, c) in enumerate(ends)]

    base = dict(n_demos=2, limit_violations=0, qp_failures=0, tick_median_us=100.0, tick_p99_us=400.0, dtwd=1.0)
    dirs = [_fake_run(tmp_path / "os", controller="operational_space", scenario="nominal", converged=1.0,
                      stop_causes={"converged": 2}, episodes=episodes((0.0004, "converged"), (0.0011, "converged")),
                      **base),
            _fake_run(tmp_path / "ik", controller="qp_ik", scenario="nominal", converged=0.5,
                      stop_causes={"converged": 1, "joint_limit": 1},
                      episodes=episodes((0.0005, "converged"), (0.0107, "joint_limit")), **base)]
    out = robot_table(dirs, tmp_path / "table", figures=False)
    rows = (out / "robot.csv").read_text().splitlines()
    header = rows[0].split(",")
    by = {r.split(",")[0]: dict(zip(header, r.split(","))) for r in rows[1:]}
    assert float(by["operational_space"]["final_error_mm"]) == pytest.approx(1.1)
    assert by["operational_space"]["stop_cause"] == "converged"
    assert float(by["qp_ik"]["final_error_mm"]) == pytest.approx(10.7)
    assert by["qp_ik"]["stop_cause"] == "joint_limit 1"
    md = (out / "robot.md").read_text()
    assert "end dist. max [mm]" in md and "stop cause" in md and "joint_limit 1" in md
