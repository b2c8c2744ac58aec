"""Preprocessing (docs/design.md §4): timing, arc-length subsampling, centring, split, stacking."""

from __future__ import annotations

import numpy as np
import pytest

from geods_cli.data import (
    Dataset,
    Trajectory,
    apply_timing,
    center_on_end,
    pause_share,
    preprocess,
    settle_dataset,
    settle_tail,
    split,
    stack,
    retime,
    subsample_arclength,
)
from geods_cli.errors import DataError


def spiral(T=20001, phase=0.0, acc=True, name="s") -> Trajectory:
    t = np.linspace(0.0, 20.0, T)
    s = (t / 20.0) ** 1.5  # non-uniform speed along the path
    r = 2.0 - 1.5 * s
    x = np.stack([r * np.cos(4 * s + phase) + 3.0, r * np.sin(4 * s + phase) - 1.0], axis=1)
    v = np.gradient(x, t, axis=0)
    return Trajectory(t=t, x=x, v=v, a=np.gradient(v, t, axis=0) if acc else None, name=name)


def spiral_set(n=7, acc=True) -> Dataset:
    trajs = [spiral(phase=0.1 * k, acc=acc, name=f"s{k}") for k in range(n)]
    return Dataset(name="spirals", dim=2, trajectories=trajs, attractor=np.array([3.5, -1.0]))


def test_subsample_arclength_spacing():
    tr = spiral()
    sub = subsample_arclength(tr, 1000)
    step = np.linalg.norm(np.diff(tr.x, axis=0), axis=1).sum() / 999
    assert 950 <= len(sub) <= 1001
    gaps = np.linalg.norm(np.diff(sub.x, axis=0), axis=1)
    max_seg = np.linalg.norm(np.diff(tr.x, axis=0), axis=1).max()
    assert np.all(gaps[:-1] >= step) and np.all(gaps[:-1] <= step + max_seg)
    assert gaps[-1] <= step + max_seg
    np.testing.assert_array_equal(sub.x[0], tr.x[0])
    np.testing.assert_array_equal(sub.x[-1], tr.x[-1])
    idx = np.searchsorted(tr.t, sub.t)  # kept rows carry their own t, v, a
    np.testing.assert_array_equal(tr.v[idx], sub.v)
    np.testing.assert_array_equal(tr.a[idx], sub.a)
    assert np.all(sub.dt > 0)


def test_subsample_rejects_bad_input():
    tr = spiral(T=50)
    with pytest.raises(DataError, match="n_points must be at least 2"):
        subsample_arclength(tr, 1)
    still = Trajectory(t=tr.t, x=np.ones_like(tr.x), v=tr.v, name="still")
    with pytest.raises(DataError, match="'still' has zero path length"):
        subsample_arclength(still)


def test_center_on_end():
    tr = center_on_end(spiral(T=100))
    np.testing.assert_array_equal(tr.x[-1], 0.0)
    np.testing.assert_array_equal(tr.v[-1], 0.0)
    np.testing.assert_array_equal(tr.a[-1], 0.0)
    assert np.all(tr.v[-2] != 0.0)


@pytest.mark.parametrize("acc", [True, False])
def test_preprocess_ends_at_origin(acc):
    ds = spiral_set(acc=acc)
    out = preprocess(ds)
    np.testing.assert_array_equal(out.attractor, 0.0)
    assert out.meta["preprocess"]["original_attractor"] == [3.5, -1.0]
    for tr in out.trajectories:
        assert 950 <= len(tr) <= 1001
        np.testing.assert_array_equal(tr.x[-1], 0.0)
        np.testing.assert_array_equal(tr.v[-1], 0.0)
        assert (tr.a is None) == (not acc)
    assert len(ds.trajectories[0]) == 20001  # input untouched


def test_split_is_deterministic_4_3():
    ds = spiral_set()
    tr1, te1 = split(ds, seed=5)
    tr2, te2 = split(ds, seed=5)
    assert len(tr1) == 4 and len(te1) == 3
    assert tr1.meta["split"] == tr2.meta["split"] and te1.meta["split"] == te2.meta["split"]
    assert tr1.meta["split"]["train"] == te1.meta["split"]["train"]
    assert tr1.meta["split"]["role"] == "train" and te1.meta["split"]["role"] == "test"
    idx_train, idx_test = tr1.meta["split"]["train"], tr1.meta["split"]["test"]
    assert sorted(idx_train + idx_test) == list(range(7))
    assert [t.name for t in tr1.trajectories] == [f"s{i}" for i in idx_train]
    assert [t.name for t in te1.trajectories] == [f"s{i}" for i in idx_test]
    assert idx_train == [int(i) for i in np.random.default_rng(5).permutation(7)[:4]]
    others = {tuple(split(ds, seed=s)[0].meta["split"]["train"]) for s in range(6)}
    assert len(others) > 1
    with pytest.raises(DataError, match="n_train=7 leaves no train or no test"):
        split(ds, seed=0, n_train=7)


def test_split_index_enumerates_every_train_set_once():
    """``index`` 0 … C(7, 4) − 1 gives each 4-subset exactly once, lexicographically, whatever the seed."""
    from itertools import combinations

    ds = spiral_set()
    sets = []
    for k in range(35):
        tr, te = split(ds, seed=k, index=k)
        assert tr.meta["split"] == {**te.meta["split"], "role": "train"} and tr.meta["split"]["index"] == k
        idx_train, idx_test = tr.meta["split"]["train"], te.meta["split"]["test"]
        assert sorted(idx_train + idx_test) == list(range(7)) and idx_test == sorted(idx_test)
        assert [t.name for t in tr.trajectories] == [f"s{i}" for i in idx_train]
        assert [t.name for t in te.trajectories] == [f"s{i}" for i in idx_test]
        sets.append(tuple(idx_train))
    assert sets == list(combinations(range(7), 4))
    assert split(ds, seed=3, index=12)[0].meta["split"]["train"] == split(ds, seed=99, index=12)[0].meta["split"]["train"]
    assert split(ds, seed=0)[0].meta["split"]["index"] is None
    assert len(split(ds, seed=0, n_train=2, index=20)[0]) == 2  # C(7, 2) = 21
    for bad in (35, -1):
        with pytest.raises(DataError, match=r"data.split_index=.* out of range: 7 demonstrations have 35 train sets of 4; choose 0 to 34"):
            split(ds, seed=0, index=bad)


def test_stack_shapes():
    ds = preprocess(spiral_set(n=3))
    X, V, A = stack(ds)
    n = sum(len(tr) for tr in ds.trajectories)
    assert X.shape == V.shape == A.shape == (n, 2)
    np.testing.assert_array_equal(X[: len(ds.trajectories[0])], ds.trajectories[0].x)
    assert stack(spiral_set(n=2, acc=False))[2] is None


def _circle_arc(n: int = 400, radius: float = 2.0, speed: float = 3.0) -> Trajectory:
    """A quarter circle ending at the origin, at constant speed, with exact v and a."""
    t = np.linspace(0.0, radius * np.pi / 2 / speed, n)
    th = np.pi / 2 - speed * t / radius                      # from the top down to angle 0
    centre = np.array([-radius, 0.0])
    x = centre + radius * np.stack([np.cos(th), np.sin(th)], axis=1)
    tangent = np.stack([np.sin(th), -np.cos(th)], axis=1)
    normal = -np.stack([np.cos(th), np.sin(th)], axis=1)     # towards the centre
    return Trajectory(t=t, x=x, v=speed * tangent, a=speed ** 2 / radius * normal, name="arc")


def test_settle_tail_kinematics_on_a_circle():
    radius, speed, frac = 2.0, 3.0, 0.2
    tr = _circle_arc(radius=radius, speed=speed)
    st = settle_tail(tr, frac)
    np.testing.assert_array_equal(st.x, tr.x)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tr.x, axis=0), axis=1))])
    length = s[-1]
    b = int(np.searchsorted(s, (1 - frac) * length))
    # untouched before the tail
    np.testing.assert_array_equal(st.t[:b], tr.t[:b])
    np.testing.assert_array_equal(st.v[:b], tr.v[:b])
    np.testing.assert_array_equal(st.a[:b], tr.a[:b])
    # the speed is continuous at b, decays linearly in the remaining arc length, 0 at the end
    sp = np.linalg.norm(st.v, axis=1)
    rate = speed / (length - s[b])
    np.testing.assert_allclose(sp[b:], rate * (length - s[b:]), rtol=1e-6, atol=1e-12)
    assert sp[b] == pytest.approx(speed, rel=1e-6) and sp[-1] == 0.0 and np.all(np.diff(sp[b:]) < 0)
    np.testing.assert_array_equal(st.a[-1], 0.0)
    # exact kinematics of the retimed circle: tangential -rate * sdot, normal sdot^2 / R
    sdot = rate * (length - s[b:-1])
    tangent = tr.v[b:-1] / speed
    normal = tr.a[b:-1] / (speed ** 2 / radius)
    a_tan = np.einsum("ij,ij->i", st.a[b:-1], tangent)
    a_nor = np.einsum("ij,ij->i", st.a[b:-1], normal)
    np.testing.assert_allclose(a_tan, -rate * sdot, rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(a_nor[2:-2], sdot[2:-2] ** 2 / radius, rtol=1e-3)   # 2nd differences: ends less exact
    # times: dt = ds / sdot, strictly increasing, and v is dx/dt of the new timing
    assert np.all(np.diff(st.t) > 0)
    mid = slice(b + 2, len(tr) - 3)
    np.testing.assert_allclose(np.gradient(st.x, st.t, axis=0)[mid], st.v[mid], rtol=2e-2, atol=1e-3)


def test_settle_tail_off_and_bad_fraction():
    tr = _circle_arc()
    assert settle_tail(tr, 0.0) is tr
    for bad in (-0.1, 1.0, 1.5, float("nan")):
        with pytest.raises(DataError, match="settle_tail"):
            settle_tail(tr, bad)


def test_settle_dataset_records_the_fraction_and_leaves_the_input():
    ds = Dataset(name="arcs", dim=2, trajectories=[_circle_arc(), _circle_arc(radius=1.0)], attractor=np.zeros(2))
    out = settle_dataset(ds, 0.1)
    assert out.meta["settle_tail"] == 0.1 and settle_dataset(ds, 0.0) is ds
    for a, b in zip(ds.trajectories, out.trajectories):
        assert np.linalg.norm(b.v[-2]) < np.linalg.norm(a.v[-2]) / 10
        np.testing.assert_array_equal(a.x, b.x)


# --------------------------------------------------------------------------- timing


@pytest.fixture(scope="module")
def franka():
    from geods_cli.data.franka import franka_dataset

    return franka_dataset()


def test_retime_keeps_the_path_at_the_speed_min_of_gain_distance_and_cap(franka):
    """The Franka recording's path at σ = min(α d, σ_max): the same path, its end points kept, the
    prescribed speed, v the derivative of x, and the recorded pause at the start gone."""
    rec = franka.trajectories[4]
    tr = retime(rec, gain=1.0, speed=0.4)
    np.testing.assert_allclose(tr.x[0], rec.x[0], atol=1e-12)
    np.testing.assert_allclose(tr.x[-1], rec.x[-1], atol=1e-12)
    near = np.sqrt(((tr.x[:, None, :] - rec.x[None, ::2, :]) ** 2).sum(-1)).min(1)
    assert near.max() < 5e-3  # every retimed point lies on the recorded path
    assert np.allclose(np.diff(tr.t), np.median(np.diff(rec.t)))
    speed = np.linalg.norm(tr.v, axis=1)
    d = np.linalg.norm(tr.x - rec.x[-1], axis=1)
    inner = slice(15, len(speed) - 15)  # away from the filter's end effects
    np.testing.assert_allclose(speed[inner], np.minimum(d[inner], 0.4), rtol=0.1, atol=0.01)
    drift = tr.x[0] + np.r_[np.zeros((1, 3)), np.cumsum(0.5 * (tr.v[1:] + tr.v[:-1]) * np.diff(tr.t)[:, None], 0)] - tr.x
    assert np.abs(drift).max() < 0.02
    a_fd = np.gradient(tr.v, tr.t, axis=0)[inner]
    assert np.median(np.abs(a_fd - tr.a[inner])) < 0.05 * np.abs(tr.a[inner]).max()  # a the derivative of v
    assert np.linalg.norm(rec.v[:50], axis=1).max() < 0.05 < speed[:50].min()


def test_auto_timing_retimes_recordings_that_pause_and_keeps_the_others(franka):
    from geods_cli.data import resolve_dataset

    retimed, how = apply_timing(franka)
    assert how == "retimed" and retimed.meta["timing"]["retime_speed"] == pytest.approx(
        0.9 * np.median([np.linalg.norm(t.v, axis=1).max() for t in franka.trajectories]))
    assert max(pause_share(t) for t in retimed.trajectories) == 0.0 < min(pause_share(t) for t in franka.trajectories)
    for name in ("arm2_demo1", "lasa/Angle", "lasa/JShape"):  # DS-generated; hand-drawn, the most pausing
        ds = resolve_dataset(name, __import__("pathlib").Path("datasets"))
        kept, how = apply_timing(ds)
        assert how == "recorded" and kept is ds
    assert apply_timing(franka, "recorded") == (franka, "recorded")
    ds = resolve_dataset("arm2_demo1", __import__("pathlib").Path("datasets"))
    assert apply_timing(ds, "retimed")[1] == "retimed"
    with pytest.raises(DataError, match="data.timing=slow is not one of"):
        apply_timing(franka, "slow")
    with pytest.raises(DataError, match="must be positive"):
        retime(franka.trajectories[0], gain=0.0, speed=0.4)


def test_auto_length_scale_brings_the_extent_into_order_one():
    from geods_cli.data import auto_length_scale

    def box(extent):
        t = np.linspace(0.0, 1.0, 50)
        x = np.stack([extent * t, 0.2 * extent * t], axis=1)
        return Dataset(name="b", dim=2, trajectories=[Trajectory(t=t, x=x, v=np.gradient(x, t, axis=0))],
                       attractor=x[-1])

    assert auto_length_scale(box(50.0)) == pytest.approx(0.1)      # LASA's millimetres: centimetres
    assert auto_length_scale(box(250.0)) == pytest.approx(0.01)
    assert auto_length_scale(box(0.74)) == auto_length_scale(box(10.0)) == auto_length_scale(box(0.1)) == 1.0
    assert auto_length_scale(box(0.004)) == pytest.approx(100.0)


def test_start_distances_measure_how_far_the_test_starts_lie_from_the_training_starts():
    """Shares of the data's extent: a test start on a training start is 0 away; one at the far
    corner of a unit box is √2 from the nearest training start, over an extent of 1."""
    import numpy as np

    from geods_cli.data import Dataset, Trajectory
    from geods_cli.data.preprocess import start_distances

    def ds(starts):
        t = np.linspace(0.0, 1.0, 20)
        trajs = [Trajectory(t, np.outer(1 - t, s), np.tile(-np.asarray(s, float), (20, 1)), name=f"d{i}")
                 for i, s in enumerate(starts)]
        return Dataset("s", 2, trajs, np.zeros(2))

    train = ds([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0001]])
    near = start_distances(train, ds([[1.0, 0.0]]))
    assert near["test_start_distance"] == 0.0
    assert near["train_start_spacing"] == pytest.approx(1.0, rel=1e-3)  # median nearest-other distance, extent 1
    far = start_distances(train, ds([[-1.0, -1.0]]))
    assert far["test_start_distance"] == pytest.approx(np.sqrt(2.0) / 2.0, rel=1e-3)  # the extent is now 2
