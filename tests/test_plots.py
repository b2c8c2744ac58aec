"""Figures name their axes in the data's units and carry a legend of what they draw."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from geods_cli import plots
from geods_cli.commands import COMMANDS
from geods_cli.compose import compose_typed
from geods_cli.data import Dataset, Trajectory
from geods_cli.models import build_model


def _set(dim: int, n: int, units: str = "m") -> Dataset:
    t = np.linspace(0.0, 1.0, 30)
    trajs = [Trajectory(t=t, x=np.outer(1.0 - t, np.arange(1, dim + 1) + k), v=np.zeros((30, dim)), name=f"d{k}")
             for k in range(n)]
    return Dataset(name="toy", dim=dim, trajectories=trajs, attractor=np.zeros(dim), units=units)


@pytest.fixture
def figures(monkeypatch):
    """The figures the plots save, kept open for inspection."""
    kept = {}
    monkeypatch.setattr(plots, "save", lambda fig, folder, name: kept.setdefault(name, fig) and [])
    yield kept
    for fig in kept.values():
        plots.plt.close(fig)


LEGEND = ["train demonstrations (2)", "test demonstrations (1)", "DS rollouts from the test starts", "attractor x*"]


@pytest.mark.parametrize("dim", [2, 3])
def test_model_figures_label_the_axes_in_the_data_units_and_have_a_legend(figures, tmp_path, dim):
    torch.manual_seed(0)
    model = build_model(compose_typed(COMMANDS["train"][0], "train", ["model=first_order",
                                                                      "model.psi.hidden=[4]"]).model, dim)
    train, test = _set(dim, 2, "mm"), _set(dim, 1, "mm")
    rollouts = np.stack([tr.x for tr in test.trajectories], axis=1)
    plots.model_figures(model, train, test, rollouts, tmp_path, n=5)
    ax = figures["streamlines"].axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x1 (mm)", "x2 (mm)")
    if dim == 3:
        assert ax.get_zlabel() == "x3 (mm)"
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts[:4] == LEGEND and (dim == 3 or texts[4] == "streamlines of the velocity field")
    if dim == 2:
        for name in ("metric", "potential"):
            assert figures[name].axes[0].get_xlabel() == "x1 (mm)"


def test_a_dataset_without_units_gets_bare_labels(figures, tmp_path):
    fig, ax = plots.plt.subplots()
    ds = _set(2, 2, units="")
    plots.demonstrations_and_rollouts(ax, ds, _set(2, 1, ""), np.zeros((3, 1, 2)), ds.attractor)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x1", "x2")
    plots.plt.close(fig)
