"""Shipped Franka demonstrations: layout, attribution, size, and rebuild from the raw files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from geods_cli.data import build_franka_folder, franka_dataset, load_dataset, load_franka_raw
from geods_cli.data.franka import shipped_franka_folder
from geods_cli.errors import DataError


def test_shipped_dataset_loads():
    ds = franka_dataset()
    assert ds.name == "franka_demos" and ds.dim == 3 and len(ds) == 7 and ds.units == "m"
    assert ds.has_acceleration
    assert sorted(len(tr) for tr in ds.trajectories) == [1035, 1038, 1046, 1172, 1181, 1182, 1204]
    np.testing.assert_allclose(ds.attractor, [0.3828, -0.6745, 0.1027], atol=1e-4)
    for tr in ds.trajectories:
        np.testing.assert_allclose(np.diff(tr.t), 0.01, atol=1e-9)
        assert np.linalg.norm(tr.x[0] - [0.38, 0.63, 0.10]) < 0.03
        assert np.linalg.norm(tr.x[-1] - ds.attractor) < 0.03
        # v and a are derivatives of the shipped positions: integrating them back drifts by
        # < 2 mm (of a 1.3 m motion) and < 0.03 m/s (of 0.4 m/s peak speed)
        x_int = tr.x[0] + cumulative_trapezoid(tr.v, tr.t, axis=0, initial=0)
        v_int = tr.v[0] + cumulative_trapezoid(tr.a, tr.t, axis=0, initial=0)
        assert np.abs(x_int - tr.x).max() < 2e-3
        assert np.abs(v_int - tr.v).max() < 3e-2


def test_shipped_folder_is_small_and_attributed():
    folder = shipped_franka_folder()
    size = sum(p.stat().st_size for p in folder.iterdir())
    assert size < 2_000_000
    readme = (folder / "README.md").read_text(encoding="utf-8")
    assert "nash169/learn-embedding" in readme and "MIT" in readme and "Bernardo Fichera" in readme


def test_rebuild_from_raw_matches_shipped(shared_data, tmp_path):
    out = build_franka_folder(shared_data / "franka-demos", tmp_path / "franka_demos")
    rebuilt, shipped = load_dataset(out), franka_dataset()
    for a, b in zip(rebuilt.trajectories, shipped.trajectories, strict=True):
        for key in "txva":
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    np.testing.assert_array_equal(rebuilt.attractor, shipped.attractor)


def test_raw_loader(shared_data):
    rec = load_franka_raw(shared_data / "franka-demos" / "demo_1.csv")
    assert rec.q.shape == rec.dq.shape == rec.tau.shape == (1038, 7)
    assert rec.x.shape == (1038, 3) and rec.twist.shape == (1038, 6)
    np.testing.assert_array_equal(franka_dataset().trajectories[0].x, np.round(rec.x, 6))


def test_raw_loader_errors(tmp_path):
    (tmp_path / "out").mkdir()
    bad = tmp_path / "demo_1.csv"
    bad.write_text("t,q1\n0,1\n")
    with pytest.raises(DataError, match=r"demo_1\.csv: missing column 'q2'"):
        load_franka_raw(bad)
    with pytest.raises(DataError, match="no raw Franka recordings"):
        build_franka_folder(tmp_path / "out", tmp_path / "out2")
