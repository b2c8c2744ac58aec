"""Shared fixtures: tiny, fast configurations of the real pipeline (outputs under tmp_path)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # `make test` runs one pytest-xdist worker per core: one torch thread each, not one per core each
    import torch

    torch.set_num_threads(1)

TINY = ["train=paper", "data.n_points=80", "model.psi.hidden=[8,8]", "train.max_epochs=30", "train.checkpoint_every=10"]


@pytest.fixture(scope="session")
def data_root(tmp_path_factory) -> Path:
    """A datasets/ root holding arm2_demo1 (generated once per test run)."""
    from geods_cli.data import generate_dataset

    root = tmp_path_factory.mktemp("datasets")
    generate_dataset("arm2_demo1", root)
    return root


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """Run commands from an empty folder so auto-named runs land in tmp_path/runs."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def tiny(data_root):
    """Overrides for a seconds-long training run on arm2_demo1."""
    return [f"data.root={data_root}", *TINY]
