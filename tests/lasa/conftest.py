"""Shared set-up of the LASA tests: a tiny trained first- and second-order job pair."""

from __future__ import annotations

import pytest

from geods_cli.tables.experiment import compose_train
from geods_cli.tables.jobs import run_job
from geods_cli.tables.jobspec import job_dir, make_spec

TINY = ["data.n_points=60", "model.psi.hidden=[8,8]", "train.max_epochs=25", "train.checkpoint_every=25"]


@pytest.fixture(scope="session")
def train_pair(data_root, tmp_path_factory):
    """``train_pair(stability)``: records of a tiny first-order and second-order job of row ``a``
    (rep 0, evaluated at dt 0.05 for 4 s) with the grid check ``stability``, in a fresh jobs folder."""

    def make(stability: dict) -> list:
        root = tmp_path_factory.mktemp("jobs")
        records = []
        for method in ("first_order", "second_order"):
            cfg = compose_train([f"model={method}", *TINY, f"data.root={data_root}"])
            spec = make_spec("t", "a", method, 0, cfg, eval_dt=0.05, eval_horizon=4.0, stability=stability)
            records.append(run_job(spec, job_dir(root, spec)))
        return records

    return make
