"""``geods simulate`` end to end on a tiny trained Franka model, and its input errors."""

from __future__ import annotations

import json

import pytest

TINY = ["dataset=franka_demos", "model.psi.hidden=[8]", "train.max_epochs=20", "data.n_points=100",
        "train.threads=1", "train.checkpoint_every=20"]
QUICK_SIM = ["sim.timeout=0.3", "sim.approach_timeout=4.0", "sim.figures=false", "sim.progress=false"]


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory, franka_demos):
    """A tiny first-order run and a second-order run started from it (incremental learning)."""
    from geods_cli.commands import run_command

    root = tmp_path_factory.mktemp("franka")
    first = run_command("train", [*TINY, "model=first_order", f"run_dir={root / 'first'}"])
    second = run_command("train", [*TINY, "model=second_order", f"init_from={first}", f"run_dir={root / 'second'}"])
    return first, second


def test_simulate_task_end_to_end(tiny_runs, tmp_path):
    """Train → simulate: the run folder holds the metrics scripts rely on, for the run's 3 test
    demonstrations (short learned phase, so no convergence is asked for)."""
    from geods_cli.commands import run_command

    first, second = tiny_runs
    out = run_command("simulate", [f"run={first}", "controller=qp_ik", *QUICK_SIM, f"run_dir={tmp_path / 'ik'}"])
    m = json.loads((out / "metrics.json").read_text())
    for key in ("dtwd", "final_error", "limit_violations", "qp_failures", "tick_median_us", "tick_p99_us",
                "rate_hz", "converged"):
        assert key in m, key
    assert m["controller"] == "qp_ik" and m["n_demos"] == 3 and m["train_run"] == str(first)
    assert m["qp_failures"] == 0
    assert m["approach_failed"] == 0  # the joint-space approach from the home pose
    assert m["deploy"] == "auto" and m["speed_floor"] == 0.02 and m["pull_weight"] == 1.0  # the deployed form
    assert (out / "config.yaml").is_file() and (out / "paths.npz").is_file()
    # second order through QP-ID with directional dissipation toward the init_from run's field
    out2 = run_command("simulate", [f"run={second}", "controller=qp_id", "deploy.directional.strength=15", *QUICK_SIM,
                                    "demos=test", f"run_dir={tmp_path / 'id'}"])
    m2 = json.loads((out2 / "metrics.json").read_text())
    assert m2["controller"] == "qp_id" and m2["directional_run"] == str(first)
    assert m2["deployed"] == f"directional dissipation (lambda 15, printed) toward {first}"
    assert m2["qp_failures"] == 0
    plain = run_command("simulate", [f"run={second}", "controller=qp_id", "deploy=none", *QUICK_SIM,
                                     f"run_dir={tmp_path / 'plain'}"])
    m3 = json.loads((plain / "metrics.json").read_text())
    assert m3["deploy"] == "none" and m3["directional_weight"] == 0.0 and m3["directional_run"] == ""


def test_controller_and_run_order_must_match(tiny_runs, tmp_path):
    from geods_cli.commands import run_command
    from geods_cli.errors import ConfigError

    first, second = tiny_runs
    with pytest.raises(ConfigError, match="second-order"):
        run_command("simulate", [f"run={first}", "controller=qp_id", f"run_dir={tmp_path / 'a'}"])
    with pytest.raises(ConfigError, match="first-order"):
        run_command("simulate", [f"run={second}", "controller=operational_space", f"run_dir={tmp_path / 'b'}"])
    with pytest.raises(ConfigError, match="must be a first-order run"):  # a second-order reference
        run_command("simulate", [f"run={second}", "controller=qp_id", "deploy.directional.strength=1",
                                 f"deploy.reference={second}", f"run_dir={tmp_path / 'c'}"])
    with pytest.raises(ConfigError, match="controller = 'pid' is not one of operational_space, qp_ik, qp_id"):
        run_command("simulate", [f"run={first}", "controller=pid", f"run_dir={tmp_path / 'd'}"])
    with pytest.raises(ConfigError, match=r"demonstration 'demo_\d' starts at .* which the Panda cannot reach"):
        run_command("simulate", [f"run={first}", "controller=qp_ik", "sim.task_offset=[1.5,0,0.1]",
                                 f"run_dir={tmp_path / 'e'}"])
    assert not any((tmp_path / n).exists() for n in "abcde")  # no run folder for rejected input


def test_the_run_replays_its_own_demonstrations_in_the_robot_frame(tiny_runs):
    """demos=test: the run's test split; demos=all: every demonstration in the dataset's order; each
    ends on the dataset's attractor (the mean recorded end point), the settings' attractor too."""
    import numpy as np

    from geods_cli.robot.task import _demos
    from geods_cli.runs import load_run

    loaded = load_run(tiny_runs[0])
    test, attractor = _demos(loaded, "test")
    every, same = _demos(loaded, "all")
    split = loaded.test.meta["split"]
    assert [d.name for d in test] == [f"demo_{i + 1}" for i in split["test"]]
    assert [d.name for d in every] == [f"demo_{i}" for i in range(1, 8)] and same == attractor
    np.testing.assert_allclose(attractor, loaded.test.meta["preprocess"]["original_attractor"])
    for d in every:
        np.testing.assert_allclose(d.positions[-1], attractor, atol=1e-12)


def test_the_task_lies_where_the_dataset_declares_it(tiny_runs, tmp_path):
    """franka_demos declares the authors' 10 cm raise in its dataset.yaml (meta.sim_task_offset),
    which the run's saved data carries; a user's folder declares none: 0; sim.task_offset wins."""
    from types import SimpleNamespace

    from geods_cli.commands import run_command
    from geods_cli.errors import ConfigError
    from geods_cli.robot.task import SimOverrides, SimulateConfig, task_offset
    from geods_cli.runs import load_run

    loaded = load_run(tiny_runs[0])
    assert loaded.test.meta["sim_task_offset"] == [0, 0, 0.1]
    assert task_offset(loaded, SimulateConfig(run="x")) == (0.0, 0.0, 0.1)
    assert task_offset(loaded, SimulateConfig(run="x", sim=SimOverrides(task_offset=(0, 0, 0.2)))) == (0.0, 0.0, 0.2)
    users = SimpleNamespace(path="mine", test=SimpleNamespace(meta={}))
    assert task_offset(users, SimulateConfig(run="x")) == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="meta.sim_task_offset must be 3 numbers"):
        task_offset(SimpleNamespace(path="bad", test=SimpleNamespace(meta={"sim_task_offset": [0, 1]})),
                    SimulateConfig(run="x"))
    with pytest.raises(ConfigError, match=r"demonstration 'demo_\d' passes .* cm below the floor plane"):
        run_command("simulate", [f"run={tiny_runs[0]}", "controller=qp_ik", "sim.task_offset=[0,0,-0.2]",
                                 f"run_dir={tmp_path / 'floor'}"])
    assert not (tmp_path / "floor").exists()
