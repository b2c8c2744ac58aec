"""Run directory names: an evaluate run's tag is the train run's name without its timestamp."""

from __future__ import annotations

import re

from geods_cli import runs
from geods_cli.commands import run_command

STAMP = r"\d{4}-\d{2}-\d{2}_\d{2}-\d{2}-\d{2}"


def test_run_tag_drops_the_leading_timestamp_only():
    assert runs.run_tag("runs/train/2024-05-01_12-00-00_arm2_demo1_first_order_s0") == "arm2_demo1_first_order_s0"
    assert runs.run_tag("runs/train/2024-05-01_12-00-00_arm2_demo1_s0_1/") == "arm2_demo1_s0_1"  # a collision's suffix kept
    assert runs.run_tag("my_run") == "my_run"  # run_dir=my_run: no timestamp
    assert runs.run_tag("2024-05-01_12-00-00") == "2024-05-01_12-00-00"  # nothing after it: unchanged
    assert runs.run_tag("x_2024-05-01_12-00-00_y") == "x_2024-05-01_12-00-00_y"  # not leading


def test_an_evaluate_run_names_its_train_run_once(tiny, workdir):
    train = run_command("train", [*tiny[:-2], "model=first_order", "train.max_epochs=2", "train.checkpoint_every=0"])
    assert re.fullmatch(STAMP + r"_arm2_demo1_first_order_s0", train.name)
    evaluate = run_command("evaluate", [f"run={train}", "eval.figures=false", "eval.check_grid=0"])
    assert re.fullmatch(STAMP + r"_arm2_demo1_first_order_s0", evaluate.name), evaluate.name
