"""Demonstrations that end at clearly different points are still shifted onto one attractor by
preprocessing, with one warning line (data.end_spread_warning)."""

from __future__ import annotations

import numpy as np
import pytest

from geods_cli.data import Dataset, Trajectory, end_spread, extent, preprocess
from geods_cli.errors import DataError


def lines(ends: list[tuple[float, float]], length: float = 1.4) -> Dataset:
    """Straight demonstrations of ``length`` along x, ending at ``ends``."""
    t = np.linspace(0.0, 2.0, 200)
    trajs = []
    for k, end in enumerate(ends):
        x = np.column_stack([end[0] - length * (1.0 - t / t[-1]), np.full_like(t, end[1])])
        trajs.append(Trajectory(t=t, x=x, v=np.gradient(x, t, axis=0), name=f"d{k}"))
    return Dataset(name="mine", dim=2, trajectories=trajs, attractor=np.mean(ends, axis=0), units="m")


def test_ends_far_apart_are_warned_of_in_one_line(capsys):
    ds = lines([(0.0, 0.0), (0.0, 1.5), (1.0, 2.0), (0.1, 0.2)])  # ends up to √(1 + 4) ≈ 2.24 m apart
    assert end_spread(ds) == pytest.approx(np.sqrt(5.0)) and extent(ds) == pytest.approx(2.4)
    out = preprocess(ds, 50)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: dataset 'mine': the demonstrations end up to 2.24 m apart, "
                                               "93 % of the data's extent (2.4 m)")
    assert "data.end_spread_warning=0.1" in err[0]
    assert out.meta["preprocess"]["end_spread_share"] == pytest.approx(np.sqrt(5.0) / 2.4)
    np.testing.assert_array_equal(out.attractor, 0.0)  # shifted all the same
    preprocess(ds, 50, end_spread_warning=1.0)  # a threshold above the spread: silent
    assert capsys.readouterr().err == ""


def test_ends_close_together_are_not_warned_of(capsys):
    ds = lines([(0.0, 0.0), (0.0, 0.1), (0.05, 0.05), (0.0, 0.12)])  # 0.12 m of a 1.45 m extent: 8 %
    preprocess(ds, 50)
    assert capsys.readouterr().err == ""
    preprocess(ds, 50, end_spread_warning=0.05)
    assert "end up to 0.12 m apart, 8 % of the data's extent (1.45 m)" in capsys.readouterr().err


def test_a_negative_threshold_is_refused():
    with pytest.raises(DataError, match=r"^data.end_spread_warning must be a share .*got -0.1; use e.g. 0.1$"):
        preprocess(lines([(0.0, 0.0), (0.0, 0.1)]), 50, end_spread_warning=-0.1)


def test_the_threshold_is_a_train_option():
    from geods_cli.commands import COMMANDS
    from geods_cli.compose import compose_typed
    from geods_cli.errors import ConfigError

    schema = COMMANDS["train"][0]
    assert compose_typed(schema, "train", []).data.end_spread_warning == 0.1
    assert compose_typed(schema, "train", ["data.end_spread_warning=0.3"]).data.end_spread_warning == 0.3
    with pytest.raises(ConfigError, match="end_spread_warning"):
        compose_typed(schema, "train", ["data.end_spread_warning=-1"])
