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


PLACES = ["reach", "high", "low", "out_of_reach"]


@pytest.mark.slow
@pytest.mark.parametrize("place", PLACES)
def test_recordings_elsewhere_in_the_workspace_settle_at_x_star(place, tmp_path, workdir):
    """The shipped recordings moved near the reach, up, down (tests/robot/recordings.py), trained
    briefly, simulated with the defaults: every episode settles within 2 mm of x* (operational
    space and QP-IK); out of reach: one line naming the demonstration and the miss, no run folder."""
    from geods_cli.errors import ConfigError

    from recordings import SHIFTS, shifted_recordings

    folder = shifted_recordings(tmp_path / place, SHIFTS[place], demos=(1, 2, 5))
    train = run_command("train", [f"dataset={folder}", "model=first_order", "data.n_train=2", "data.split_seed=0",
                                  "train.max_epochs=300"])
    if place == "out_of_reach":
        with pytest.raises(ConfigError) as err:
            run_command("simulate", [f"run={train}", "controller=qp_ik", f"run_dir={tmp_path / 'refused'}"])
        msg = str(err.value)
        assert "\n" not in msg and "which the Panda cannot reach" in msg and " mm (tolerance 1 mm)" in msg
        assert not (tmp_path / "refused").exists()
        return
    for controller in ("operational_space", "qp_ik"):
        m = _metrics(run_command("simulate", [f"run={train}", f"controller={controller}", "sim.progress=false",
                                              "sim.figures=false"]))
        assert m["converged"] == 1.0 and m["stop_cause"] == "converged", (controller, m["stop_cause"])
        assert all(e["final_error"] <= 0.002 for e in m["episodes"]), (controller, m["episodes"])
