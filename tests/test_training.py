"""Training: determinism, resume after interruption, divergence handling, incremental learning."""

import math

import pytest
import torch

from geods_cli.config import ModelConfig, PsiConfig, TrainSettings
from geods_cli.errors import TrainingDiverged
from geods_cli.models import build_model
from geods_cli.training import TrainData, TrainState, fit


def _data(order=2, n=200, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1
    v = -x + 0.3 * torch.sin(3 * x.flip(-1))
    a = -x - 2 * v + 0.5 * torch.cos(2 * x)
    return TrainData(x, v, a if order == 2 else None)


def _model(kind="second_order", seed=0):
    torch.manual_seed(seed)
    return build_model(ModelConfig(kind=kind, psi=PsiConfig(hidden=[8, 8])), 2)


SET = TrainSettings(max_epochs=40, checkpoint_every=10, dtype="float64")


def test_same_seed_same_loss_curve():
    h1 = fit(_model(), _data(), SET)
    h2 = fit(_model(), _data(), SET)
    assert h1.loss == h2.loss and len(h1.loss) == 40
    assert h1.loss[-1] < 0.5 * h1.loss[0]


def test_interrupt_then_resume_reproduces_uninterrupted_run():
    full_model = _model()
    full = fit(full_model, _data(), SET)
    saved = {}

    def on_epoch(epoch, loss, lr):
        if epoch == 23:
            raise KeyboardInterrupt

    model = _model()
    with pytest.raises(KeyboardInterrupt):
        fit(model, _data(), SET, on_epoch=on_epoch, on_checkpoint=lambda s: saved.update(state=s))
    state: TrainState = saved["state"]
    assert state.epoch == 23 and state.history["stop_reason"] == "interrupted"
    resumed_model = _model(seed=99)  # different init: everything must come from the state
    resumed = fit(resumed_model, _data(), SET, state=state)
    assert resumed.loss == full.loss
    for a, b in zip(full_model.state_dict().values(), resumed_model.state_dict().values()):
        torch.testing.assert_close(a, b, atol=0, rtol=0)


def test_divergence_stops_and_keeps_last_good_state():
    settings = TrainSettings(max_epochs=200, lr=50.0, checkpoint_every=1, dtype="float64", divergence_factor=10.0,
                             weight_decay=0.0)
    model = _model("first_order")
    saved = {}
    with pytest.raises(TrainingDiverged, match="diverged"):
        fit(model, _data(order=1), settings, on_checkpoint=lambda s: saved.update(state=s))
    assert saved["state"].history["stop_reason"] == "diverged"
    assert all(torch.isfinite(p).all() for p in model.parameters())
    losses = saved["state"].history["loss"]
    assert all(math.isfinite(v) for v in losses)


def test_nan_data_detected_as_divergence():
    data = _data()
    data.x[3, 0] = float("nan")
    with pytest.raises(TrainingDiverged):
        fit(_model(), data, SET)


def test_stops_on_tolerance():
    settings = TrainSettings(max_epochs=5000, tol=1e-3, dtype="float64")
    hist = fit(_model("first_order"), _data(order=1), settings)
    assert hist.stop_reason == "converged" and len(hist.loss) < 5000
