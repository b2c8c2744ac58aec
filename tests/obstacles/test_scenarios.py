"""Behaviour of the obstacle scenarios: the margins hold, the paper's second-order claims are
measured, the hybrid leaves a cavity, and a run writes its artefacts."""

import csv
import json
import math

import numpy as np
import pytest
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix, rollout
from geods_cli.dynamics.modifiers import deform
from geods_cli.geometry import FlatEmbedding, PsiMLP
from geods_cli.geometry.kernels import ChartKernels, GaussianProfile, sigma_from_radius
from geods_cli.obstacles import build_scenario, run_obstacles, settings_from_dict
from geods_cli.obstacles.metrics import per_start_metrics
from geods_cli.obstacles.runner import simulate
from geods_cli.obstacles.suite import suite_settings
from geods_cli.obstacles.task import run_obstacles_task

F64 = torch.float64
NO_PLOTS = {"plots": {"enabled": False}}


def _measure(settings):
    sc = build_scenario(settings)
    ro = simulate(sc.system, sc.starts, settings)
    m = per_start_metrics(ro.x, ro.v, settings.rollout.dt, sc.field.system.attractor, sc.obstacle, settings.metrics)
    return sc, ro, m


def test_first_order_direct_never_enters_a_ball_from_20_random_starts():
    """20 seeded random starts in a box behind the ball; the ball lies on most straight paths."""
    g = torch.Generator().manual_seed(0)
    x0 = torch.stack([torch.rand(20, generator=g, dtype=F64) * 0.4 - 1.1,
                      torch.rand(20, generator=g, dtype=F64) * 0.3 - 0.15], -1)
    centre, radius = torch.tensor([[-0.5, 0.0]], dtype=F64), 0.1
    ker = ChartKernels(centre, GaussianProfile(sigma_from_radius(radius, 0.5)), 2.0)
    base = FirstOrderDS(FlatEmbedding(2), SPDMatrix(2, "spherical", 1.0, False).double())
    ro = rollout(deform(base, ker), x0, dt=0.01, steps=1200)
    dist = (ro.x - centre).norm(dim=-1)
    assert dist.min() > radius  # never enters
    assert (ro.x[-1].norm(dim=-1) < 0.02).all()  # stability kept: the attractor is still reached
    # without the deformation most of these starts would cross the ball
    free = rollout(base, x0, dt=0.01, steps=1200)
    assert ((free.x - centre).norm(dim=-1).min(0).values < radius).sum() >= 10


def test_first_order_direct_on_a_learned_field_keeps_the_margin():
    torch.manual_seed(3)
    psi = PsiMLP(2, hidden=(16, 16)).double()
    with torch.no_grad():
        for p in psi.parameters():
            p.mul_(0.5)
    model = FirstOrderDS(psi, SPDMatrix(2, "spherical", 1.0, False).double())
    s = settings_from_dict({"motion": "first", "starts": {"count": 16}, "rollout": {"duration": 12.0}, **NO_PLOTS})
    sc = build_scenario(s, field_system=model)
    ro = simulate(sc.system, sc.starts, s)
    m = per_start_metrics(ro.x, ro.v, s.rollout.dt, sc.field.system.attractor, sc.obstacle, s.metrics)
    inc = sc.included
    assert not m.penetrated[inc].any() and m.reached[inc].all()


def test_velocity_dependent_second_order_reaches_where_static_stagnates():
    base = {"starts": {"count": 12}, **NO_PLOTS}
    static = suite_settings("ball_second_static", base)
    velocity = suite_settings("ball_second_velocity", base)
    _, _, ms = _measure(static)
    _, _, mv = _measure(velocity)
    assert not mv.penetrated.any() and mv.reached.all()
    assert not ms.penetrated.any()
    # the static deformation stalls the motion after the obstacle: measured, not assumed
    assert ms.stagnated.sum() >= mv.stagnated.sum() + 6
    assert np.median(ms.stagnation_time) > 3 * max(np.median(mv.stagnation_time), 0.1)
    assert np.median(ms.t_reach) > np.median(mv.t_reach) + 3.0


def test_hybrid_slides_off_a_semicircle_where_harmonic_motion_stagnates():
    """24 seeded starts at rest on the suite's ±30° arc behind the semicircle (every straight path
    to x* blocked): the hybrid field never enters the obstacle and all reach x* within the
    horizon (any start that does not must lie within 2° of the mirror axis, where no symmetric
    field can take it around). The harmonic field, from starts 12° and 20° off the axis, stays
    trapped."""
    hyb = suite_settings("semicircle_hybrid", {"starts": {"count": 24}, **NO_PLOTS})
    assert hyb.rollout.method == "rk4"
    sc, _, mh = _measure(hyb)
    assert not mh.penetrated.any()
    assert mh.reached.mean() >= 0.95
    assert (sc.starts.axis_angle.numpy()[~mh.reached] < 2.0).all()
    angles = np.radians([-20.0, -12.0, 12.0, 20.0]) + math.pi
    centre = np.array([-0.6, 0.0])
    pts = (centre + 0.5 * np.stack([np.cos(angles), np.sin(angles)], 1)).tolist()
    _, _, mc = _measure(suite_settings("semicircle_harmonic", {"starts": {"kind": "list", "points": pts}, **NO_PLOTS}))
    assert not mc.reached.any() and mc.stagnated.all()


def test_hybrid_goes_around_the_horseshoe():
    """8 seeded starts behind the horseshoe (its cavity spans ±135°): none enters the obstacle,
    all reach x* within the 120 s horizon."""
    _, _, mh = _measure(suite_settings("horseshoe_hybrid", {"starts": {"count": 8}, **NO_PLOTS}))
    assert not mh.penetrated.any()
    assert mh.reached.all()


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["semicircle", "horseshoe"])
def test_concave_hybrid_claim_over_32_starts(shape):
    """The suite's claim on its 32 starts: penetrated = 0 and reached ≥ 0.95."""
    _, _, mh = _measure(suite_settings(f"{shape}_hybrid", NO_PLOTS))
    assert len(mh.reached) == 32
    assert not mh.penetrated.any()
    assert mh.reached.mean() >= 0.95


def test_run_obstacles_writes_artefacts(tmp_path):
    s = settings_from_dict({"name": "small", "motion": "second_velocity", "starts": {"count": 4},
                            "rollout": {"duration": 3.0}, "plots": {"resolution": 16, "formats": ["png"]}})
    metrics = run_obstacles(s, tmp_path)
    for key in ("reached", "penetrated", "min_clearance", "stagnated", "path_ratio", "n_starts"):
        assert key in metrics
    assert 0.0 <= metrics["reached"] <= 1.0 and 0.0 <= metrics["penetrated"] <= 1.0
    rows = list(csv.DictReader((tmp_path / "starts.csv").open()))
    assert len(rows) == 4 and {"x0_1", "v0_2", "min_clearance", "path_ratio"} <= set(rows[0])
    assert (tmp_path / "summary.md").read_text().startswith("# Obstacle scenario `small`")
    for fig in ("field", "metric", "surface", "ellipses"):
        assert (tmp_path / "figures" / f"{fig}.png").stat().st_size > 0
    assert np.load(tmp_path / "rollouts.npz")["x"].shape[1] == 4


def test_task_runs_one_scenario_into_the_given_directory(tmp_path):
    run_dir = run_obstacles_task({"run_dir": str(tmp_path / "run"), "name": "t", "starts": {"count": 3},
                                  "rollout": {"duration": 1.0}, **NO_PLOTS})
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["n_starts"] + metrics["axis_n_starts"] == 3
    assert (run_dir / "config.yaml").is_file() and (run_dir / "starts.csv").is_file()


def test_trained_second_order_field_needs_a_second_order_motion():
    torch.manual_seed(0)
    first = FirstOrderDS(PsiMLP(2, hidden=(8,)).double(), SPDMatrix(2, "spherical", 1.0, False).double())
    from geods_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="second-order field"):
        build_scenario(settings_from_dict({"motion": "hybrid"}), field_system=first)
    second = SecondOrderDS(FlatEmbedding(2), SPDMatrix(2, "spherical", 1.0, False).double(),
                           SPDMatrix(2, "spherical", 2.0, False).double())
    with pytest.raises(ConfigError, match="first-order field"):
        build_scenario(settings_from_dict({"motion": "first"}), field_system=second)


@pytest.mark.slow
def test_learned_arm2_field_direct_deformation_keeps_out_of_a_ball_on_a_test_demo(data_root, workdir):
    """The suite's learned-field rows on a freshly trained arm2_demo1 first-order model (paper
    budget, seed 0): from the 3 test starts and 29 jittered copies, the direct deformation never
    enters the ball and every start reaches x*; the classical ambient metric is measured beside it."""
    from geods_cli.commands import run_command

    train = run_command("train", [f"data.root={data_root}", "dataset=arm2_demo1", "model=first_order", "seed=0"])
    _, _, direct = _measure(suite_settings("arm2_direct_32", NO_PLOTS, arm2_run=train))
    assert len(direct.reached) == 32
    assert not direct.penetrated.any() and direct.reached.all()
    _, _, classical = _measure(suite_settings("arm2_classical_32", NO_PLOTS, arm2_run=train))
    assert classical.reached.all()  # stability kept; it may cut through the ball (reported, not asserted)


def test_a_run_whose_rollouts_enter_the_obstacle_warns_in_one_line_and_in_its_summary(tmp_path, capsys):
    base = {"motion": "first", "starts": {"count": 6}, "rollout": {"duration": 3.0}, **NO_PLOTS}
    entered = run_obstacles(settings_from_dict({"name": "bare", "kernel": {"weight": 0.0}, **base}), tmp_path / "a")
    err = capsys.readouterr().err.strip().splitlines()
    assert entered["penetrated"] > 0  # no deformation: the flat field runs through the ball
    n = round(entered["penetrated"] * entered["n_starts"])
    assert err == [f"geods obstacles: warning: {n} of {entered['n_starts']} rollouts "
                   f"({100 * entered['penetrated']:.0f} %) enter the obstacle in scenario 'bare' "
                   "(min_clearance < 0; see summary.md)"]
    assert "**Warning:**" in (tmp_path / "a" / "summary.md").read_text()
    kept = run_obstacles(settings_from_dict({"name": "kept", **base}), tmp_path / "b")
    assert kept["penetrated"] == 0 and "warning" not in capsys.readouterr().err
    assert "**Warning:**" not in (tmp_path / "b" / "summary.md").read_text()
