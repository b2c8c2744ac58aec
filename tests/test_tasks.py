"""The paper's row a (arm2_demo1) reproduced within its error bars (slow: full training budgets).

Thresholds: the published mean + 2 std under the paper_code convention — first order
0.20 ± 0.16 → 0.52, second order 0.15 ± 0.06 → 0.27 (docs/design.md §4).
"""

import json

import pytest

from geods_cli.commands import run_command


@pytest.mark.slow
@pytest.mark.parametrize("kind,bound", [("first_order", 0.52), ("second_order", 0.27)])
def test_arm2_demo1_dtwd_within_published_error_bar(kind, bound, data_root, workdir):
    train = run_command("train", [f"data.root={data_root}", "dataset=arm2_demo1", f"model={kind}", "seed=0"])
    ev = run_command("evaluate", [f"run={train}", "eval.convention=paper_code", "eval.figures=false"])
    m = json.loads((ev / "metrics.json").read_text())
    assert m["dtwd"] <= bound, m
    assert m["final_distance"] < 0.05  # the rollouts end at the attractor


def test_warm_start_is_init_from_a_first_order_run_in_one_run(data_root, workdir):
    """train.warm_start: the second order fits the first-order flow on its own ψ and K first, then
    itself: the same model, bit for bit, as a first-order run followed by init_from=<it>."""
    import torch

    from geods_cli.runs import load_run

    tiny = [f"data.root={data_root}", "data.n_points=80", "model.psi.hidden=[8,8]", "train.max_epochs=25",
            "train.checkpoint_every=0"]
    warm = run_command("train", [*tiny, "model=second_order", "train.warm_start=true"])
    first = run_command("train", [*tiny, "model=first_order"])
    chained = run_command("train", [*tiny, "model=second_order", f"init_from={first}"])
    m = json.loads((warm / "metrics.json").read_text())
    assert m["warm_start_epochs"] == 25 and m["epochs"] == 25
    a, b = load_run(warm).model.state_dict(), load_run(chained).model.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    # the warm start's first-order fit is kept: it is the first-order run's model, the second order's reference
    from geods_cli.deployment import first_order_reference

    kept, ref = load_run(warm).warm_start, load_run(first).model.state_dict()
    assert kept.state_dict().keys() == ref.keys()
    for k in ref:
        torch.testing.assert_close(kept.state_dict()[k], ref[k], rtol=0, atol=0)
    assert first_order_reference(load_run(warm)).source == f"{warm}:warm_start"
    assert first_order_reference(load_run(chained)).source == str(first)
    assert load_run(first).warm_start is None and first_order_reference(load_run(first)) is None


def test_evaluate_checks_the_grid_for_the_plain_and_the_deployed_system(data_root, workdir):
    """geods evaluate's grid-start check: the plain system and its deployed form, a first order with
    its speed floor and a second order started from it steered toward it (shares in [0, 1])."""
    tiny = [f"data.root={data_root}", "train=paper", "data.n_points=80", "model.psi.hidden=[8,8]",
            "train.max_epochs=20", "train.checkpoint_every=0"]
    check = ["eval.figures=false", "eval.check_grid=3", "eval.check_horizon=30"]
    first = run_command("train", [*tiny, "model=first_order"])
    second = run_command("train", [*tiny, "model=second_order", f"init_from={first}"])
    m1, m2 = (json.loads((run_command("evaluate", [f"run={run}", *check]) / "metrics.json").read_text())
              for run in (first, second))
    for m in (m1, m2):
        assert m["check_starts"] == m["check_starts_deployed"] == 9
        assert 0.0 <= m["check_reached"] <= 1.0 and 0.0 <= m["check_reached_deployed"] <= 1.0
    # the speed floor follows the same paths, never slower: every start the plain flow brings in, it does too
    assert m1["check_reached"] > 0 and m1["check_reached_deployed"] >= m1["check_reached"]
    off = json.loads((run_command("evaluate", [f"run={first}", "eval.figures=false", "eval.check_grid=0"])
                      / "metrics.json").read_text())
    assert "check_reached" not in off


def test_training_in_scaled_units_saves_the_model_in_the_data_units(data_root, workdir):
    """data.length_scale=c: the model trains on c·x (its checkpoint in those units), and the loaded run
    is the same DS in the data's units, ẋ = f_c(c x)/c (a resume keeps the scale: test_cli)."""
    import torch

    from geods_cli.models import build_model
    from geods_cli.runs import load_checkpoint, load_run

    tiny = [f"data.root={data_root}", "data.n_points=80", "model.psi.hidden=[8,8]", "train.max_epochs=20",
            "train.checkpoint_every=0", "model=first_order"]
    run = run_command("train", [*tiny, "data.length_scale=0.5"])
    assert json.loads((run / "metrics.json").read_text())["length_scale"] == 0.5
    loaded, ck = load_run(run), load_checkpoint(run)
    raw = build_model(loaded.config.model, 2, loaded.train.attractor).double()
    assert ck.length_scale == 0.5
    raw.load_state_dict({k: v.double() for k, v in ck.state.model.items()})
    x = torch.as_tensor(loaded.test.trajectories[0].x)
    with torch.no_grad():
        torch.testing.assert_close(loaded.model(x), raw(0.5 * x) / 0.5, rtol=1e-10, atol=1e-12)
    plain = run_command("train", tiny)  # auto on the arm's radians: unscaled
    assert json.loads((plain / "metrics.json").read_text())["length_scale"] == 1.0


def test_a_checkpoint_round_trips_and_a_malformed_one_is_named(tmp_path):
    """runs.Checkpoint: saved and loaded field for field; a file that loads but lacks the training
    state, a newer format, or no model is refused with the file and what is wrong; an older
    checkpoint without numerics, scale or warm start reads with their defaults."""
    import torch

    from geods_cli.errors import RunError
    from geods_cli.runs import NUMERICS_NOT_RECORDED, Checkpoint, load_checkpoint, save_checkpoint
    from geods_cli.training import TrainState

    state = TrainState({"w": torch.arange(3.0)}, {"state": {}}, {"last_epoch": 4}, 4, {"loss": [1.0, 0.5]},
                       torch.get_rng_state(), None)
    save_checkpoint(tmp_path, Checkpoint(state, [[0, "torch x"]], {"k": torch.ones(2)}, 0.1))
    ck = load_checkpoint(tmp_path)
    assert ck.state.epoch == 4 and ck.state.history == {"loss": [1.0, 0.5]} and ck.length_scale == 0.1
    assert torch.equal(ck.state.model["w"], torch.arange(3.0)) and torch.equal(ck.warm_start["k"], torch.ones(2))
    assert ck.numerics == [[0, "torch x"]] and torch.equal(ck.state.rng, state.rng)
    raw = Checkpoint(state, [[0, "x"]]).to_file()
    for key in ("numerics", "length_scale", "warm_start", "best", "format"):
        raw.pop(key)
    torch.save(raw, tmp_path / "checkpoint.pt")
    old = load_checkpoint(tmp_path)
    assert old.numerics == [[0, NUMERICS_NOT_RECORDED]] and old.length_scale == 1.0 and old.warm_start is None
    no_optimizer = {k: v for k, v in raw.items() if k != "optimizer"}
    for broken, says in ((no_optimizer, "lacks optimizer"), (dict(raw, format=99), "newer"), ({"epoch": 1}, "no model state")):
        torch.save(broken, tmp_path / "checkpoint.pt")
        with pytest.raises(RunError, match=says) as err:
            load_checkpoint(tmp_path)
        assert str(tmp_path) in str(err.value) and "\n" not in str(err.value)
