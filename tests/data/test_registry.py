"""Registry: names, folders under root, generate refuses to overwrite, paths are imported."""

from __future__ import annotations

import numpy as np
import pytest

from geods_cli.data import (
    dataset_folder,
    dataset_names,
    generate_dataset,
    load_dataset,
    resolve_dataset,
    save_dataset,
)
from geods_cli.errors import DataError


def test_names():
    names = dataset_names()
    arm2 = ["arm2_reference"] + [f"arm2_demo{i}" for i in range(1, 7)] + ["arm2_random"]
    assert names[:8] == arm2
    assert "franka_demos" in names and "lasa/Sine" in names and len(names) == 39


def test_folders(tmp_path):
    assert dataset_folder("arm2_random", tmp_path, seed=3) == tmp_path / "arm2_random_seed3"
    assert dataset_folder("arm2_random", tmp_path) == tmp_path / "arm2_random_seed0"
    assert dataset_folder("lasa/angle", tmp_path) == tmp_path / "lasa" / "Angle"
    assert dataset_folder("arm2_demo1", tmp_path) == tmp_path / "arm2_demo1"


def test_generate_then_resolve_then_refuse(tmp_path):
    path = generate_dataset("arm2_random", tmp_path, seed=3, duration=0.1)
    assert path == tmp_path / "arm2_random_seed3"
    ds = resolve_dataset("arm2_random", tmp_path, seed=3)  # read from the folder
    assert ds.meta["seed"] == 3 and ds.meta["duration"] == 0.1 and len(ds.trajectories[0]) == 101
    with pytest.raises(DataError, match=r"arm2_random_seed3 already exists; .*overwrite=True"):
        generate_dataset("arm2_random", tmp_path, seed=3)
    generate_dataset("arm2_random", tmp_path, seed=3, overwrite=True, duration=0.2)
    assert len(resolve_dataset("arm2_random", tmp_path, seed=3).trajectories[0]) == 201
    other = resolve_dataset("arm2_random", tmp_path, seed=4, duration=0.1)  # built, not read
    assert other.meta["seed"] == 4


def test_folder_holding_another_dataset_is_reported(tmp_path):
    ds = resolve_dataset("lasa/Angle")
    save_dataset(ds, dataset_folder("lasa/Sine", tmp_path))
    with pytest.raises(DataError, match="holds dataset 'lasa/Angle', not 'lasa/Sine'"):
        resolve_dataset("lasa/Sine", tmp_path)


def test_lasa_and_franka_through_registry(tmp_path):
    path = generate_dataset("lasa/Angle", tmp_path)
    assert path == tmp_path / "lasa" / "Angle"
    np.testing.assert_array_equal(
        resolve_dataset("lasa/Angle", tmp_path).trajectories[3].x,
        resolve_dataset("lasa/Angle", tmp_path / "elsewhere").trajectories[3].x,
    )
    ds = resolve_dataset("franka_demos", tmp_path)  # not under root: the shipped folder
    assert ds.dim == 3 and len(ds) == 7


def test_paths_are_imported(tmp_path):
    folder = generate_dataset("lasa/Sine", tmp_path)
    assert resolve_dataset(str(folder)).name == "lasa/Sine"  # a dataset folder
    csv = sorted(folder.glob("*.csv"))[0]
    ds = resolve_dataset(str(csv))  # one CSV file in the header format
    assert len(ds) == 1 and ds.dim == 2
    ds = resolve_dataset(str(folder / "*.csv"))  # a glob pattern
    assert len(ds) == 7 and ds.name == "imported"
    assert load_dataset(folder).name == "lasa/Sine"


def test_unknown_name():
    with pytest.raises(DataError, match="unknown dataset 'arm3_demo1'"):
        resolve_dataset("arm3_demo1")
    with pytest.raises(DataError, match="unknown dataset 'nope'"):
        generate_dataset("nope")


def test_unknown_lasa_shape_lists_shapes():
    with pytest.raises(DataError, match="unknown LASA shape 'Circle'; choose one of Angle"):
        resolve_dataset("lasa/Circle")


def test_importer_options_rejected_for_registered_names():
    with pytest.raises(DataError, match=r"option\(s\) dt do not apply to dataset 'arm2_demo1'"):
        resolve_dataset("arm2_demo1", dt=0.01)
