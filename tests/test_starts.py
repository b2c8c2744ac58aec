"""Where a training starts (:mod:`geods_cli.models`): the start the config selects, the one
critical-damping rule, and a run directory that records what ran."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from geods_cli import runs
from geods_cli.commands import run_command
from geods_cli.config import FirstOrderConfig, FlowConfig, SecondOrderConfig, SPDConfig, TrainConfig, TrainSettings
from geods_cli.errors import ConfigError
from geods_cli.models import build_model, critically_damp, resolve_start, start_from


def _cfg(**kw) -> TrainConfig:
    model = kw.pop("model", SecondOrderConfig())
    train = kw.pop("train", TrainSettings())
    return TrainConfig(model=model, train=train, **kw)


def test_auto_picks_the_start_the_other_settings_select_and_explicit_starts_are_checked():
    second, first = SecondOrderConfig(), FirstOrderConfig()
    assert resolve_start(_cfg(model=second)) == "warm_start"      # the default training warm-starts a second order
    assert resolve_start(_cfg(model=second, train=TrainSettings(warm_start=False))) == "fresh"
    assert resolve_start(_cfg(model=second, train=TrainSettings(warm_start=True))) == "warm_start"
    assert resolve_start(_cfg(model=first, train=TrainSettings(warm_start=True))) == "fresh"  # warm start: 2nd only
    assert resolve_start(_cfg(model=second, init_from="r", train=TrainSettings(warm_start=True))) == "from_run"
    descent = replace(first, stiffness=SPDConfig(init_mode="descent"))
    assert resolve_start(_cfg(model=descent)) == "descent"
    assert resolve_start(_cfg(model=second, start="warm_start", train=TrainSettings(warm_start=False))) == "warm_start"
    assert resolve_start(_cfg(model=second, start="fresh", train=TrainSettings(warm_start=True))) == "fresh"
    for cfg, match in [(_cfg(start="from_run"), "needs init_from"),
                       (_cfg(start="fresh", init_from="r"), "use start=from_run"),
                       (_cfg(model=first, start="warm_start"), "needs model=second_order"),
                       (_cfg(model=FlowConfig(), start="descent"), "manifold model")]:
        with pytest.raises(ConfigError, match=match):
            resolve_start(cfg)


def test_critical_damping_is_one_rule_that_keeps_an_explicit_or_random_damping():
    """D follows K (2√K) only for the default damping start; the authors' random draw and an explicit
    init survive a start from a first-order run (they were overwritten there before)."""
    torch.manual_seed(0)
    source = build_model(FirstOrderConfig(), 2).double()
    with torch.no_grad():
        source.stiffness.raw.add_(0.3)   # a K other than the built one
    k = source.stiffness().detach()
    w, q = torch.linalg.eigh(k)
    crit = 2.0 * q @ torch.diag(w.sqrt()) @ q.T
    for damping, follows in [(SPDConfig(init=None), True), (SPDConfig(init=None, init_mode="random"), False),
                             (SPDConfig(init=3.0), False)]:
        torch.manual_seed(1)
        model = build_model(SecondOrderConfig(damping=damping), 2).double()
        before = model.damping().detach().clone()
        start_from(model, source, "src", damping)
        assert torch.allclose(model.stiffness(), k)
        if follows:
            assert torch.allclose(model.damping(), crit, atol=1e-10)
        else:
            assert torch.equal(model.damping().detach(), before)
    first = build_model(FirstOrderConfig(), 2)
    before = {k: v.clone() for k, v in first.state_dict().items()}
    critically_damp(first, SPDConfig(init=None))   # a first order has no D: left as it is
    assert all(torch.equal(v, first.state_dict()[k]) for k, v in before.items())


def test_a_run_records_the_start_and_the_settings_it_ran(data_root, workdir):
    """config.yaml holds the resolved start (and, for Rana's flow, the optimiser it switches to), so the
    run directory describes its run; metrics.json names the start too."""
    tiny = [f"data.root={data_root}", "data.n_points=60", "train.max_epochs=8", "train.checkpoint_every=0"]
    second = run_command("train", [*tiny, "model=second_order", "model.psi.hidden=[8,8]"])   # train=fast: warm start
    saved = runs.read_yaml(second / runs.CONFIG)
    assert saved["start"] == "warm_start" and runs.read_metrics(second)["start"] == "warm_start"
    assert runs.load_run(second).warm_start is not None
    rana = run_command("train", [*tiny, "model=euclideanizing_flow_rana", "model.n_layers=2", "model.n_features=8"])
    cfg = runs.read_yaml(rana / runs.CONFIG)
    assert cfg["start"] == "fresh"
    assert (cfg["train"]["lr"], cfg["train"]["loss"], cfg["train"]["grad_clip"]) == (1e-4, "smooth_l1", 1.0)
    model = runs.load_run(rana).model
    assert float(model.scale.max()) != 1.0   # the data-box normalisation it trained with, saved with it
