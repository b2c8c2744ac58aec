"""The simulation protocol: its files, scoring, push recovery, obstacle clearance, demo data."""

from __future__ import annotations

import json

import numpy as np
import pytest


def test_simulation_writes_a_self_describing_folder(tmp_path, short_demo, short_settings):
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.report import write_simulation
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(2.0)
    settings = short_settings("operational_space", figures=True, frames=1)
    sim = simulate(first, second, [short_demo], settings, frames_dir=tmp_path / "frames")
    assert [ep.name for ep in sim.episodes] == ["short"] and sim.nominals == [None]
    ep = sim.episodes[0]
    # the joint approach runs without the task-space controller, whose ticks alone are timed
    assert ep.switch is not None and not ep.controlled[:ep.switch].any()
    assert ep.controlled[ep.switch:].all()
    assert sim.metrics["tick_median_us"] == pytest.approx(
        np.median(ep.tick_s[ep.controlled].sum(1)) * 1e6)
    write_simulation(tmp_path, sim)
    m = sim.metrics
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["dtwd"] == pytest.approx(m["dtwd"])
    for key in ("dtwd", "dtwd_paper_text", "dtwd_per_point", "final_error", "limit_violations",
                "torque_saturation_ticks", "qp_failures", "tick_median_us", "tick_p99_us",
                "rate_hz", "converged"):
        assert key in m
    arrays = np.load(tmp_path / "paths.npz")
    assert {"short/p", "short/q", "short/tau", "short/reference"} <= set(arrays.files)
    assert arrays["short/p"].shape[1] == 3 and arrays["short/q"].shape[1] == 7
    for stem in ("paths3d", "joints", "tick_hist"):
        for ext in (".png", ".pdf"):
            assert (tmp_path / "figures" / f"{stem}{ext}").stat().st_size > 0
    assert len(list((tmp_path / "frames").glob("short_*.png"))) == 1
    rows = (tmp_path / "episodes.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("short,")


def test_dtwd_grows_with_distance_from_the_demonstration(model, world, short_demo,
                                                        short_settings):
    """Same executed motion scored against the demonstration and against a copy shifted 5 cm:
    the per-point DTW grows by ≈5 cm."""
    from dataclasses import replace

    from geods_cli.robot.controllers import make_controller
    from geods_cli.robot.episode import linear_ds, run_episode
    from geods_cli.robot.scoring import episode_metrics

    first, second = linear_ds(2.0)
    s = short_settings("qp_id")
    ep = run_episode(world, make_controller(s.controller, model, 1e-3), first, second,
                     short_demo, s)
    base = episode_metrics(ep, model, s)
    far = episode_metrics(replace(ep, reference=ep.reference + [0.0, 0.0, 0.05]), model, s)
    assert base["dtwd_per_point"] < 0.01
    assert far["dtwd_per_point"] == pytest.approx(0.05, abs=0.01)
    assert far["dtwd"] > 3 * base["dtwd"]


def test_push_is_rejected_and_recovered(short_demo, short_settings):
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.settings import PushSettings
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(1.0)
    settings = short_settings(
        "operational_space", timeout=8.0,
        push=PushSettings(enabled=True, force=(0.0, 0.0, 30.0), start=0.5, duration=0.1))
    sim = simulate(first, second, [short_demo], settings)
    assert sim.nominals[0] is not None and sim.episodes[0].push_window is not None
    m = sim.metrics
    assert m["push_recovered"] == 1.0 and m["converged"] == 1.0
    assert m["push_peak_deviation"] > 0.01  # the push did displace the flange
    assert m["push_recovery_time"] < 5.0
    assert m["limit_violations"] == 0


def test_obstacle_clearance_is_measured(short_demo, short_settings):
    """A linear DS ignores the sphere: on the straight path the clearance is the distance from
    the line minus the radius (negative when the sphere sits on the line)."""
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.settings import ObstacleSettings
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(2.0)
    start = short_demo.positions[0] - short_demo.positions[-1]  # DS coordinates of the start
    mid = 0.5 * start
    normal = np.cross(start, [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    off = simulate(first, second, [short_demo], short_settings(
        "qp_id", obstacle=ObstacleSettings(enabled=True, center=tuple(mid + 0.1 * normal),
                                           radius=0.04))).metrics
    assert off["obstacle_min_clearance"] == pytest.approx(0.06, abs=0.01)
    assert off["obstacle_collisions"] == 0
    on = simulate(first, second, [short_demo], short_settings(
        "qp_id", obstacle=ObstacleSettings(enabled=True, center=tuple(mid), radius=0.04))).metrics
    assert on["obstacle_min_clearance"] < -0.03 and on["obstacle_collisions"] == 1


def test_bad_demonstrations_are_rejected(short_settings):
    from geods_cli.errors import DataError
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(1.0)
    with pytest.raises(DataError, match="shape"):
        simulate(first, second, [np.zeros((10, 2))], short_settings("qp_ik"))
    with pytest.raises(DataError, match="at least one"):
        simulate(first, second, [], short_settings("qp_ik"))


def test_franka_demos_load(franka_demos):
    assert len(franka_demos) == 7
    for d in franka_demos:
        assert d.positions.shape[1] == 3 and len(d.positions) > 1000
        assert np.linalg.norm(d.positions[0] - [0.38, 0.63, 0.10]) < 0.05
        assert np.linalg.norm(d.positions[-1] - [0.38, -0.675, 0.10]) < 0.05
        if d.joints is not None:
            assert d.joints.shape == (len(d.positions), 7)
    ends = np.mean([d.positions[-1] for d in franka_demos], axis=0)
    np.testing.assert_allclose(ends, [0.3828, -0.6745, 0.1027], atol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", ("operational_space", "qp_ik", "qp_id"))
def test_linear_ds_on_the_franka_test_demos(name, franka_demos, tmp_path):
    """The full protocol (raise 10 cm, joint approach from home to the start, linear DS to the
    attractor) on demonstrations 5–7: every run hands over, converges within the limits."""
    from geods_cli.robot.controllers import ControllerSettings
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.report import write_simulation
    from geods_cli.robot.settings import SimulateSettings
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(0.5)
    settings = SimulateSettings(controller=ControllerSettings(name=name), progress=False,
                                timeout=25.0)
    sim = simulate(first, second, franka_demos[4:7], settings, frames_dir=tmp_path / "frames")
    write_simulation(tmp_path, sim)
    m = sim.metrics
    assert m["approach_failed"] == 0
    assert m["converged"] == 1.0
    assert m["limit_violations"] == 0
    assert m["qp_failures"] == 0
    assert m["torque_saturation_ticks"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ("qp_ik", "qp_id"))
def test_push_recovery_for_the_qp_controllers(name, short_demo, short_settings):
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.settings import PushSettings
    from geods_cli.robot.simulate import simulate

    first, second = linear_ds(1.0)
    settings = short_settings(
        name, timeout=8.0,
        push=PushSettings(enabled=True, force=(0.0, 0.0, 30.0), start=0.5, duration=0.1))
    m = simulate(first, second, [short_demo], settings).metrics
    assert m["push_recovered"] == 1.0
    assert m["push_peak_deviation"] > 0.002
    assert m["limit_violations"] == 0 and m["qp_failures"] == 0
