"""The robot table (geods_cli.tables.robot) from ``geods simulate`` run folders, its results page, and
``geods reproduce tables=[robot]``: composed, checked, run on given simulate runs."""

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


def _fake_nominal(folder):
    return _fake_run(folder, controller="operational_space", scenario="nominal", dtwd=1.0, dtwd_std=0.1,
                     tick_median_us=100.0, n_demos=3, converged=1.0, limit_violations=0, qp_failures=0,
                     tick_p99_us=400.0, torque_saturation_ticks=0, final_error=0.005, train_run="runs/train/x")


def test_robot_results_page(tmp_path):
    from geods_cli.tables.robot import results_page, robot_table

    out = robot_table([_fake_nominal(tmp_path / "os")], tmp_path / "table")
    page = results_page(out, tmp_path / "docs", "geods reproduce tables=[robot]", "cpu X, 2 cores").read_text()
    assert page.startswith("<!-- written by: geods reproduce tables=[robot] -->")
    assert "# Robot results" in page and "## Simulated Franka" in page and "1.00 ± 0.10" in page
    assert f"Run directory: `{out}`" in page and "Machine: cpu X, 2 cores" in page
    assert (tmp_path / "docs" / "robot" / "robot.png").is_file()


def _reproduce(*overrides):
    from geods_cli.compose import compose_typed
    from geods_cli.tables.schema import ReproduceConfig

    return compose_typed(ReproduceConfig, "reproduce", list(overrides))


def test_geods_reproduce_builds_the_robot_table_from_simulate_runs(tmp_path, workdir):
    """tables=[robot] with robot.simulate_runs: the table and its page from finished simulate runs,
    nothing trained or simulated, no job run."""
    from geods_cli.reproduce import run_reproduce

    runs = [_fake_nominal(tmp_path / "os"),
            _fake_run(tmp_path / "ik", controller="qp_ik", scenario="obstacle", dtwd=2.0, n_demos=3, converged=1.0,
                      limit_violations=0, qp_failures=0, obstacle_min_clearance=0.02, obstacle_collisions=0)]
    cfg = _reproduce("tables=[robot]", f"robot.simulate_runs=[{runs[0]},{runs[1]}]", f"out_dir={tmp_path / 'out'}",
                     f"jobs_dir={tmp_path / 'jobs'}", f"docs_dir={tmp_path / 'docs'}")
    out = run_reproduce(cfg)
    assert out == tmp_path / "out"
    for name in ("robot.md", "robot.tex", "robot.csv", "robot_scenarios.csv", "figures/robot.png"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["jobs"] == 0 and json.loads(m["robot_simulate_runs"]) == [str(r) for r in runs]
    page = (tmp_path / "docs" / "robot.md").read_text()
    assert page.startswith("<!-- written by: geods reproduce") and "# Robot results" in page
    assert (out / "robot.md").read_text().strip() in page and "Reactivity scenarios" in page
    assert not (workdir / "runs" / "train").exists() and not (workdir / "runs" / "simulate").exists()


def test_the_robot_defaults_compose_and_the_yaml_restates_them():
    """conf/reproduce.yaml's robot section is RobotTableConfig's defaults (the Makefile's three
    scenarios); robot is a default table; the quick profile keeps it to tiny runs."""
    from dataclasses import asdict

    from geods_cli.tables.schema import RobotTableConfig, check_reproduce

    cfg = _reproduce()
    assert cfg.robot == RobotTableConfig() and asdict(cfg.robot)["scenarios"] == ["nominal", "push", "obstacle"]
    assert "robot" in cfg.tables
    check_reproduce(cfg)
    quick = _reproduce("profile=quick")
    assert "robot" in quick.tables and "train.max_epochs=20" in quick.robot.train
    assert "sim.timeout=0.3" in quick.robot.simulate
    check_reproduce(quick)


@pytest.mark.parametrize("overrides,message", [
    (["robot.scenarios=[nominal,wobble]"],
     "robot.scenarios[1] = 'wobble' is not one of nominal, push, obstacle"),
    (["robot.controllers=[pid]"], "robot.controllers[0] = 'pid' is not one of operational_space, qp_ik, qp_id"),
    (["robot.first_run=/no/such/run"],
     "robot.first_run = '/no/such/run' is not a directory; pass a franka_demos geods train run, or "
     "robot.first_run=null to train one"),
    (["robot.simulate_runs=[/no/such/run]"],
     "robot.simulate_runs[0] = '/no/such/run' is not a finished geods simulate run (no metrics.json); pass the "
     "folders geods simulate printed"),
    (["robot.scenarios=[]"], "robot.controllers and robot.scenarios must each name at least one; or give "
                             "robot.simulate_runs to tabulate finished simulate runs"),
    (['robot.simulate=["sim.timeout=-1"]'], "robot.simulate: sim.timeout = -1 is out of range (must be > 0)"),
    (['robot.simulate=["sim.no_such_key=1"]'], "robot.simulate: unknown config key 'sim.no_such_key' for geods "
                                              "simulate; see conf/simulate.yaml (add keys with +key=value only if "
                                              "you know why)"),
    (['robot.train=["train.lr=0"]'], "robot.train: train.lr = 0 is out of range (must be > 0)"),
])
def test_a_bad_robot_table_is_refused_in_one_line(overrides, message):
    from geods_cli.errors import ConfigError
    from geods_cli.tables.schema import check_reproduce

    with pytest.raises(ConfigError) as err:
        check_reproduce(_reproduce("tables=[robot]", *overrides))
    assert str(err.value) == message


def test_geods_reproduce_refuses_a_bad_robot_table_before_any_run(tmp_path, workdir):
    from typer.testing import CliRunner

    from geods_cli.cli import app

    res = CliRunner().invoke(app, ["reproduce", "tables=[robot]", "robot.scenarios=[wobble]",
                                   f"out_dir={tmp_path / 'never'}"])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert lines == ["geods reproduce: error: robot.scenarios[0] = 'wobble' is not one of nominal, push, obstacle"]
    assert not (tmp_path / "never").exists()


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
