"""Training: determinism, resume after interruption, divergence handling, incremental learning."""

import math

import pytest
import torch

from geods_cli.config import MODEL_CONFIGS, PsiConfig, TrainSettings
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
    return build_model(MODEL_CONFIGS[kind](psi=PsiConfig(hidden=[8, 8])), 2)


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


def test_train_data_applies_settle_tail_to_the_training_set_only():
    """``data.settle_tail`` retimes what the loss sees; the saved train/test demonstrations stay raw."""
    from types import SimpleNamespace

    import numpy as np

    from geods_cli.data import Dataset, Trajectory
    from geods_cli.tasks import _train_data

    t = np.linspace(0.0, 1.0, 50)
    x = np.stack([1.0 - t, np.zeros_like(t)], axis=1)          # a line ending at the origin at speed 1
    tr = Trajectory(t=t, x=x, v=np.tile([-1.0, 0.0], (50, 1)), a=np.zeros((50, 2)), name="line")
    ds = Dataset(name="line", dim=2, trajectories=[tr], attractor=np.zeros(2))
    raw = _train_data(SimpleNamespace(order=2), ds)
    tailed = _train_data(SimpleNamespace(order=2), ds, 0.2)
    assert torch.equal(raw.x, tailed.x) and torch.equal(raw.v[:39], tailed.v[:39])
    assert tailed.v[-2].norm() < 0.2 * raw.v[-2].norm()
    assert (tailed.a[41:-1, 0] > 0).all()                        # braking: acceleration against the motion
    assert np.array_equal(ds.trajectories[0].v, tr.v)


# A learning rate at which Adam's full-batch loss spikes, so that the last iterate is not the best.
SPIKY = TrainSettings(max_epochs=80, lr=0.1, checkpoint_every=10, dtype="float64", weight_decay=0.0, keep_best=False,
                      stall_window=None)  # the full budget, the last iterate: the paper's rules


def test_keep_best_returns_the_lowest_loss_iterate_of_the_same_run():
    from dataclasses import replace

    from geods_cli.training import loss_fn

    data = _data(order=1)
    last_model = _model("first_order")
    last = fit(last_model, data, SPIKY)
    kept_model = _model("first_order")
    kept = fit(kept_model, data, replace(SPIKY, keep_best=True))
    assert kept.loss == last.loss  # the optimisation is untouched, only the returned iterate differs
    final_last = float(loss_fn(last_model, data).detach())
    assert min(last.loss) < final_last  # the case this exists for: the run ends above its best
    assert kept.kept_epoch == min(range(len(last.loss)), key=last.loss.__getitem__)
    assert kept.kept_loss == min(last.loss) == kept.final_loss
    assert float(loss_fn(kept_model, data).detach()) == pytest.approx(kept.kept_loss, rel=1e-12)
    # the kept parameters are those of the same run stopped after kept_epoch updates
    stopped = _model("first_order")
    fit(stopped, data, replace(SPIKY, max_epochs=kept.kept_epoch))
    for a, b in zip(stopped.state_dict().values(), kept_model.state_dict().values()):
        torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert last.kept_epoch is None and last.final_loss == last.loss[-1]


def test_keep_best_survives_interrupt_and_resume():
    from dataclasses import replace

    settings = replace(SPIKY, keep_best=True)
    full_model = _model("first_order")
    full = fit(full_model, _data(order=1), settings)
    saved = {}

    def on_epoch(epoch, loss, lr):
        if epoch == full.kept_epoch + 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(_model("first_order"), _data(order=1), settings, on_epoch=on_epoch,
            on_checkpoint=lambda s: saved.update(state=s))
    assert saved["state"].best["epoch"] == full.kept_epoch
    resumed_model = _model("first_order", seed=99)
    resumed = fit(resumed_model, _data(order=1), settings, state=saved["state"])
    assert (resumed.kept_epoch, resumed.kept_loss) == (full.kept_epoch, full.kept_loss)
    for a, b in zip(full_model.state_dict().values(), resumed_model.state_dict().values()):
        torch.testing.assert_close(a, b, atol=0, rtol=0)


def test_trailing_calm_counts_the_last_small_changes():
    from geods_cli.training import trailing_calm

    assert trailing_calm([], 0.1) == 0 and trailing_calm([1.0], 0.1) == 0
    assert trailing_calm([1.0, 0.5, 0.45, 0.44], 0.1) == 2
    assert trailing_calm([1.0, 0.99, 0.98, 0.5], 0.1) == 0


def test_resume_inside_a_convergence_run_stops_where_the_uninterrupted_one_does():
    """The convergence count (|Δloss| ≤ tol for tol_patience iterations) continues across a resume."""
    settings = TrainSettings(max_epochs=300, checkpoint_every=1, dtype="float64", tol=2e-3, tol_patience=6)
    full = fit(_model(), _data(), settings)
    assert full.stop_reason == "converged"
    stop = len(full.loss)
    saved = {}

    def on_epoch(epoch, loss, lr):
        if epoch == stop - 3:  # three iterations into the last calm stretch
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(_model(), _data(), settings, on_epoch=on_epoch, on_checkpoint=lambda s: saved.update(state=s))
    resumed = fit(_model(seed=99), _data(), settings, state=saved["state"])
    assert resumed.stop_reason == "converged" and resumed.loss == full.loss


def test_stalled_compares_the_running_minimum_over_the_window():
    from geods_cli.training import stalled

    assert not stalled([1.0, 0.5], 2, 0.1)  # shorter than the window
    assert stalled([1.0, 0.95, 0.95, 0.95], 2, 0.1)  # 0.95 > 0.9 · 0.95: < 10 % better in 2 iterations
    assert not stalled([1.0, 0.95, 0.9, 0.8], 2, 0.1)  # 0.8 ≤ 0.9 · 0.95


def test_stall_rule_stops_early_and_resumes_to_the_same_stop():
    settings = TrainSettings(max_epochs=400, checkpoint_every=1, dtype="float64", tol=0.0,
                             stall_window=20, stall_improvement=0.05)
    full = fit(_model(), _data(), settings)
    assert full.stop_reason == "stalled" and 20 < len(full.loss) < 400
    lowest = [min(full.loss[: i + 1]) for i in range(len(full.loss))]
    assert lowest[-1] > 0.95 * lowest[-21] and lowest[-2] <= 0.95 * lowest[-22]  # stopped at the first stall
    saved = {}

    def on_epoch(epoch, loss, lr):
        if epoch == len(full.loss) - 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(_model(), _data(), settings, on_epoch=on_epoch, on_checkpoint=lambda s: saved.update(state=s))
    resumed = fit(_model(seed=99), _data(), settings, state=saved["state"])
    assert resumed.stop_reason == "stalled" and resumed.loss == full.loss


def test_compile_that_fails_falls_back_to_eager_with_one_warning(monkeypatch, caplog):
    """train.compile where torch.compile cannot work: one warning line, then the eager run, bit for bit."""
    import logging

    def broken_compile(fn, **kwargs):
        def call():
            raise RuntimeError("no C++ compiler found\nsecond line of the report")

        return call

    eager = fit(_model(), _data(), SET)
    monkeypatch.setattr(torch, "compile", broken_compile)
    with caplog.at_level(logging.WARNING, logger="geods"):
        fallen = fit(_model(), _data(), TrainSettings(**{**SET.__dict__, "compile": True}))
    assert fallen.loss == eager.loss
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "train.compile" in warnings[0] and "no C++ compiler found" in warnings[0]
    assert "\n" not in warnings[0]


@pytest.mark.slow
def test_compiled_training_equals_eager_within_float32_rounding():
    """torch.compile of loss and backward (inductor): the same loss curve up to float32 rounding."""
    data = _data(order=1).to(torch.float32)
    settings = TrainSettings(max_epochs=30, checkpoint_every=0)
    eager = fit(_model("first_order"), data, settings)
    compiled = fit(_model("first_order"), data, TrainSettings(max_epochs=30, checkpoint_every=0, compile=True))
    assert len(compiled.loss) == 30
    torch.testing.assert_close(torch.tensor(compiled.loss), torch.tensor(eager.loss), rtol=1e-4, atol=0)


@pytest.mark.slow
def test_compiled_ef_training_equals_eager_within_float32_rounding():
    """train.compile applies to the Euclideanizing Flow too (its custom cos/sin autograd node included)."""
    from geods_cli.dynamics.flows import EuclideanizingFlow

    data = _data(order=1).to(torch.float32)

    def model():
        torch.manual_seed(0)
        return EuclideanizingFlow(2, n_layers=4, n_features=32)

    eager = fit(model(), data, TrainSettings(max_epochs=20, checkpoint_every=0))
    compiled = fit(model(), data, TrainSettings(max_epochs=20, checkpoint_every=0, compile=True))
    assert len(compiled.loss) == 20 and compiled.loss[-1] < 0.7 * compiled.loss[0]
    torch.testing.assert_close(torch.tensor(compiled.loss), torch.tensor(eager.loss), rtol=1e-4, atol=0)


def test_fit_keeps_freed_memory_first(monkeypatch):
    import geods_cli.training as training

    calls = []
    monkeypatch.setattr(training, "keep_freed_memory", lambda: calls.append(1) or True)
    fit(_model(), _data(), TrainSettings(max_epochs=2, dtype="float64"))
    assert calls == [1]


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="glibc's allocator")
def test_kept_memory_is_reused_by_the_next_iteration_without_page_faults():
    # An EF step on 2000 points allocates and frees MiB-sized (points x features) tensors; with glibc's
    # default thresholds the kernel maps them in again every iteration (thousands of faults per step).
    import platform
    import resource

    from geods_cli.dynamics.flows import EuclideanizingFlow
    from geods_cli.training import keep_freed_memory

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    assert keep_freed_memory()
    g = torch.Generator().manual_seed(0)
    x, v = torch.randn(2000, 2, generator=g), torch.randn(2000, 2, generator=g)
    model = EuclideanizingFlow(2, n_layers=4)

    def step():
        torch.nn.functional.mse_loss(model(x), v).backward()

    for _ in range(3):
        step()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):
        step()
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 3
    assert faults < 1000, f"{faults:.0f} page faults per step: freed memory went back to the kernel"
