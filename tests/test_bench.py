"""``make bench``'s pieces: the side-by-side epoch timing of the methods and the CSV it writes
(the numbers themselves are never asserted: tests do not time)."""

import csv

from geods_cli.bench import _write_csv, bench_epochs


def test_bench_epochs_times_every_method_on_the_same_points():
    out = bench_epochs(threads=1, steps=1, rounds=1)
    assert set(out) == {"euclideanizing_flow", "first_order", "second_order", "latent_first_order"}
    assert len({t["n_points"] for t in out.values()}) == 1
    assert all(t["seconds_per_epoch"] > 0 for t in out.values())


def test_bench_csv_has_one_row_per_number(tmp_path):
    rows = [("step", "train step, order 1", "closed form", 11.3, "ms"), ("epoch", "first_order", "arm2", 0.016, "s")]
    _write_csv(rows, tmp_path / "b" / "bench.csv")
    read = list(csv.DictReader((tmp_path / "b" / "bench.csv").open()))
    assert [r["what"] for r in read] == ["train step, order 1", "first_order"]
    assert list(read[0]) == ["section", "what", "path", "value", "unit"] and float(read[1]["value"]) == 0.016


def test_step_parts_and_fit_epoch_report_every_part():
    import torch

    from geods_cli.bench import _fit_epoch_ms, _step_parts
    from geods_cli.config import TrainSettings
    from geods_cli.dynamics.flows import EuclideanizingFlow
    from geods_cli.training import TrainData

    g = torch.Generator().manual_seed(0)
    data = TrainData(torch.randn(50, 2, generator=g), torch.randn(50, 2, generator=g))
    parts = _step_parts(EuclideanizingFlow(2, n_layers=2, n_features=8), data, TrainSettings(), steps=2, warmup=1)
    assert set(parts) == {"zero_grad", "forward", "loss", "backward", "float(loss)", "adam", "step", "faults"}
    assert parts["step"] >= max(parts["forward"], parts["backward"]) > 0 and parts["faults"] >= 0
    assert _fit_epoch_ms(EuclideanizingFlow(2, n_layers=2, n_features=8), data, TrainSettings(), epochs=4, skip=1) > 0
