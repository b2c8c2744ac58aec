"""Run directories written by an earlier version keep loading: ``tests/fixtures/stored_runs`` holds a
tiny first- and second-order train run of arm2_demo1 (the second warm-started, so its checkpoint
keeps the first-order fit) and the evaluate run of each, written by geods 0.1.0 before the deploy,
start and protocol changes, with ``reference_field.npz``: the field that version computed at 16
states (and the warm start's)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from geods_cli import runs
from geods_cli.commands import run_command

STORED = Path(__file__).resolve().parent / "fixtures" / "stored_runs"


@pytest.mark.parametrize("order,kind", [(1, "first_order"), (2, "second_order")])
def test_a_stored_train_run_loads_and_computes_the_field_it_did(order, kind):
    loaded = runs.load_run(STORED / f"train_{kind}")
    ref = np.load(STORED / f"train_{kind}" / "reference_field.npz")
    assert loaded.model.order == order and loaded.config.start == "auto"   # written before the start was recorded
    y = loaded.field(ref["x"], ref["v"] if order == 2 else None)
    np.testing.assert_allclose(y, ref["y"], rtol=1e-12, atol=1e-12)
    if order == 2:
        with torch.no_grad():
            warm = loaded.warm_start(torch.as_tensor(ref["x"])).numpy()
        np.testing.assert_allclose(warm, ref["warm"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kind", ["first_order", "second_order"])
def test_a_stored_run_evaluates_to_the_numbers_its_version_wrote(kind, tmp_path, workdir):
    """Today's geods evaluate on the stored train run gives the stored evaluate run's metrics (the
    test rollouts of the trained system: a code path that did not change), and the stored evaluate
    run's records still read."""
    train = tmp_path / "train"
    shutil.copytree(STORED / f"train_{kind}", train)
    old = runs.read_metrics(STORED / f"evaluate_{kind}")
    assert runs.read_yaml(STORED / f"evaluate_{kind}" / runs.CONFIG)["command"] == "evaluate"
    new = run_command("evaluate", [f"run={train}", "eval.figures=false", "eval.check_grid=0", "eval.horizon=2.0",
                                   f"run_dir={tmp_path / 'eval'}"])
    metrics = json.loads((new / runs.METRICS).read_text())
    for key in ("rmse", "cs", "dtwd", "rmse_paper_text", "dtwd_paper_text"):
        assert metrics[key] == pytest.approx(old[key], rel=1e-12, abs=1e-15), key
