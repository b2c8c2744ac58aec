"""A user's own recordings end to end: the seven shipped Franka demonstrations copied into a folder
of plain CSV files (no dataset.yaml), imported with `dataset=<folder>`, trained and simulated with
the default options and the authors' 4/3 split (slow: four trainings and three simulations).

What must hold: every approach from the home pose succeeds, every test demonstration converges,
and the executed paths' DTWD is at most 1.5× the DTWD of the model's own rollouts (`geods
evaluate`), so the robot executes what was learned; with a sphere on the path (QP-IK, QP-ID) every
demonstration still converges without touching it.
"""

from __future__ import annotations

import json
import shutil

import pytest

from geods_cli.commands import run_command

SPLIT = "data.split_seed=228"  # train demo_1..4, test demo_5..7 (the authors' split)


@pytest.fixture(scope="module")
def user_folder(tmp_path_factory):
    from geods_cli.data.franka import shipped_franka_folder

    folder = tmp_path_factory.mktemp("my_recordings")
    for csv in sorted(shipped_franka_folder().glob("demo_*.csv")):
        shutil.copy(csv, folder / csv.name)
    assert not (folder / "dataset.yaml").exists()
    return folder


def _metrics(run) -> dict:
    return json.loads((run / "metrics.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("model,controllers", [("first_order", ["operational_space", "qp_ik"]),
                                               ("second_order", ["qp_id"])])
def test_user_recordings_are_executed_as_learned(model, controllers, user_folder, workdir):
    train = run_command("train", [f"dataset={user_folder}", f"model={model}", SPLIT])
    assert _metrics(train)["timing"] == "retimed"  # the recordings pause: retimed by default
    own = _metrics(run_command("evaluate", [f"run={train}", "eval.figures=false", "eval.check_grid=0"]))["dtwd"]
    for controller in controllers:
        m = _metrics(run_command("simulate", [f"run={train}", f"controller={controller}", "sim.progress=false",
                                              "sim.figures=false"]))
        assert m["n_demos"] == 3 and m["approach_failed"] == 0 and m["converged"] == 1.0, (controller, m)
        assert m["limit_violations"] == 0, (controller, m)
        assert m["dtwd"] <= 1.5 * own, (controller, m["dtwd"], own)
    # the obstacle scenario (a sphere on the path, the manifold deformed around it): still converges
    m = _metrics(run_command("simulate", [f"run={train}", f"controller={controllers[-1]}", "scenario=obstacle",
                                          "sim.progress=false", "sim.figures=false"]))
    assert m["converged"] == 1.0 and m["limit_violations"] == 0 and m["obstacle_collisions"] == 0, m
