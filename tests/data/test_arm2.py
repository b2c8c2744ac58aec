"""Two-link arm generator: reproduces the authors' files, seeded random sets, kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import GOLDEN

from geods_cli.data import arm2_dataset, read_demonstration
from geods_cli.data.arm2 import (
    ARM2_NAMES,
    ARM2_SETS,
    arm2_forward_kinematics,
    arm2_inverse_kinematics,
    arm2_random_set,
)
from geods_cli.errors import DataError

TOL = 1e-9  # the generator reproduces the authors' files to ~4e-15


@pytest.mark.parametrize("key", ["demo1", "reference"])
def test_first_trajectory_matches_authors_file(key, shared_data, arm2_first_trajectories):
    ref = np.loadtxt(shared_data / "arm2-paper" / f"{key}_1.csv.gz")
    t, got = arm2_first_trajectories[key]
    assert got.shape == ref.shape == (20001, 6)
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12)


@pytest.mark.parametrize("key", ["demo1", "reference"])
def test_first_trajectory_matches_golden_slice(key, arm2_first_trajectories):
    golden = read_demonstration(GOLDEN / f"arm2_{key}_1_every500.csv")
    t, got = arm2_first_trajectories[key]
    assert len(golden) == 41
    np.testing.assert_allclose(t[::500], golden.t, rtol=0, atol=1e-12)
    expected = np.hstack([golden.x, golden.v, golden.a])
    np.testing.assert_allclose(got[::500], expected, rtol=0, atol=TOL)


def test_dataset_layout_short():
    ds = arm2_dataset("arm2_demo2", duration=0.5)
    assert ds.name == "arm2_demo2" and ds.units == "rad" and ds.dim == 2 and len(ds) == 7
    for tr, q0 in zip(ds.trajectories, ARM2_SETS["demo2"].q0, strict=True):
        assert tr.x.shape == tr.v.shape == tr.a.shape == (501, 2)
        np.testing.assert_array_equal(tr.x[0], q0)
        np.testing.assert_array_equal(tr.v[0], 0.0)
        np.testing.assert_array_equal(tr.a[-1], 0.0)  # as in the authors' files
    np.testing.assert_allclose(
        arm2_forward_kinematics(ds.attractor), ARM2_SETS["demo2"].target, rtol=0, atol=1e-12
    )


def test_random_set_is_reproducible_and_within_bounds():
    a, ca = arm2_random_set(3)
    b, cb = arm2_random_set(3)
    c, _ = arm2_random_set(4)
    assert a == b and np.array_equal(ca, cb) and a != c
    assert np.all(np.abs(ca) <= math.pi) and np.all(np.abs(a.target) <= 1.0)
    off = np.asarray(a.q0) - ca
    assert len(a.q0) == 7
    assert np.all(np.abs(off[:, 0]) <= 0.1 + 0.005) and np.all(np.abs(off[:, 1]) <= 0.05 + 0.005)
    np.testing.assert_array_equal(np.round(a.q0, 2), a.q0)


def test_random_dataset_is_reproducible():
    d1 = arm2_dataset("arm2_random", seed=7, duration=0.2)
    d2 = arm2_dataset("arm2_random", seed=7, duration=0.2)
    assert d1.meta["seed"] == 7 and d1.meta["q0"] == d2.meta["q0"]
    for t1, t2 in zip(d1.trajectories, d2.trajectories, strict=True):
        np.testing.assert_array_equal(t1.x, t2.x)
        np.testing.assert_array_equal(t1.a, t2.a)
    np.testing.assert_allclose(arm2_forward_kinematics(d1.attractor), d1.meta["target"], atol=1e-12)


def test_fixed_set_rejects_seed_and_unknown_name():
    with pytest.raises(DataError, match="takes no seed"):
        arm2_dataset("arm2_demo1", seed=1)
    with pytest.raises(DataError, match="unknown arm2 set 'arm2_demo9'"):
        arm2_dataset("arm2_demo9")


def test_kinematics_closed_form_and_ik():
    rng = np.random.default_rng(0)
    for q in rng.uniform(-math.pi, math.pi, size=(5, 2)):
        x = arm2_forward_kinematics(q)
        expect = [-math.sin(q[0]) - math.sin(q.sum()), math.cos(q[0]) + math.cos(q.sum())]
        np.testing.assert_allclose(x, expect, atol=1e-14)
        q_ik = arm2_inverse_kinematics(x, q + 0.01)
        np.testing.assert_allclose(q_ik, q, atol=1e-9)
    with pytest.raises(DataError, match="out of reach"):
        arm2_inverse_kinematics([2.5, 0.0], [0.0, 0.0])


@pytest.mark.slow
@pytest.mark.parametrize("name", ARM2_NAMES)
def test_full_sets(name):
    ds = arm2_dataset(name, seed=1 if name == "arm2_random" else None)
    assert len(ds) == 7 and all(len(tr) == 20001 for tr in ds.trajectories)
    # after 20 s the PD law is still creeping towards the target (up to ~9 cm away in demo4),
    # on the IK branch of the attractor
    target = np.asarray(ds.meta["target"])
    for tr in ds.trajectories:
        gap_start = np.linalg.norm(arm2_forward_kinematics(tr.x[0]) - target)
        gap_end = np.linalg.norm(arm2_forward_kinematics(tr.x[-1]) - target)
        assert gap_end < 0.15 and gap_end < gap_start
        assert np.linalg.norm(tr.x[-1] - ds.attractor) < 0.2


def test_bad_duration():
    with pytest.raises(DataError, match="positive duration"):
        arm2_dataset("arm2_demo1", duration=-1.0)
    with pytest.raises(DataError, match="fewer than 10"):
        arm2_dataset("arm2_demo1", duration=0.002)
