"""Config boundary: settings_from_dict validates keys, types, choices and ranges; conf/obstacles.yaml is valid."""

import dataclasses
import json
from pathlib import Path

import pytest

from geods_cli.errors import ConfigError
from geods_cli.obstacles import ObstacleSettings, settings_from_dict, settings_to_dict
from geods_cli.obstacles.suite import SUITE, suite_settings

CONF = Path(__file__).resolve().parents[2] / "conf"


def test_defaults_round_trip():
    s = ObstacleSettings()
    assert settings_from_dict(settings_to_dict(s)) == s
    assert settings_from_dict({}) == s


@pytest.mark.parametrize(
    "bad, words",
    [
        ({"bogus": 1}, ["unknown key bogus"]),
        ({"kernel": {"wieght": 2.0}}, ["unknown key kernel.wieght", "weight"]),
        ({"starts": {"count": "many"}}, ["starts.count", "integer"]),
        ({"starts": {"count": -1}}, ["starts.count = -1 is out of range (must be >= 0)"]),
        ({"starts": {"count": 3.5}}, ["starts.count", "integer"]),
        ({"kernel": {"weight": "heavy"}}, ["kernel.weight", "number"]),
        ({"plots": {"enabled": "maybe"}}, ["plots.enabled", "true or false"]),
        ({"flat": {"attractor": 0.0}}, ["flat.attractor", "list"]),
        ({"obstacle": "ball"}, ["obstacle", "mapping"]),
        ({"motion": "third"}, ["motion", "first"]),
        ({"obstacle": {"shape": "donut"}}, ["obstacle.shape", "semicircle"]),
        ({"kernel": {"epsilon": 1.5}}, ["kernel.epsilon = 1.5 is out of range (must be in (0, 1))"]),
        ({"motion": "geodesic"}, ["starts.speed"]),
        ({"flat": {"attractor": [0.0, 0.0, 0.0]}}, ["flat.attractor", "flat.dim"]),
        ({"dissipation": {"norm": "riemannian"}}, ["dissipation.norm", "metric"]),
        ({"dissipation": {"norm": "metric", "in_metric": True}}, ["dissipation.in_metric", "no sign"]),
        ({"dissipation": {"speed_scale": 0.0}}, ["dissipation.speed_scale = 0.0 is out of range (must be > 0)"]),
        ({"dissipation": {"speed_scale": "slow"}}, ["dissipation.speed_scale", "a number or null"]),
        ({"dissipation": {"gate_at_rest": 0.1}}, ["dissipation.gate_at_rest", "needs a speed_scale"]),
        ({"dissipation": {"gate_at_rest": -1.0, "speed_scale": 0.1}}, ["dissipation.gate_at_rest", "must be > 0"]),
        ({"dissipation": {"gate_at_rest": 0.1, "speed_scale": 0.1, "gate_mode": "both"}}, ["dissipation.gate_mode", "push, pull"]),
        ({"obstacle": {"facing": "north"}}, ["obstacle.facing", "'attractor' or a number"]),
    ],
)
def test_rejects_bad_settings_with_one_line(bad, words):
    with pytest.raises(ConfigError) as err:
        settings_from_dict(bad)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_integers_are_accepted_as_floats_and_lists_as_tuples():
    s = settings_from_dict({"kernel": {"weight": 3}, "flat": {"attractor": [1, 0]}, "obstacle": {"center": [0, 1]}})
    assert s.kernel.weight == 3.0 and isinstance(s.kernel.weight, float)
    assert s.flat.attractor == (1.0, 0.0)
    assert s.obstacle.center == (0.0, 1.0)


def test_every_obstacle_and_motion_preset_composes_into_valid_settings():
    from geods_cli.obstacles.suite import preset

    shapes = sorted(p.stem for p in (CONF / "obstacle").glob("*.yaml"))
    motions = sorted(p.stem for p in (CONF / "motion").glob("*.yaml"))
    assert {"ball", "semicircle", "horseshoe", "square", "custom", "arm2_demo"} <= set(shapes)
    assert motions == ["first", "geodesic", "hybrid", "second_static", "second_velocity"]
    for shape in shapes:
        for motion in motions:
            s = settings_from_dict(preset([f"obstacle={shape}", f"motion={motion}"]))
            assert s.motion == motion and s.obstacle.shape in ("ball", "semicircle", "horseshoe", "square", "custom")


def test_the_obstacle_preset_wins_over_the_motion_preset():
    """A shape's working settings (kernels, damping, horizon) hold whatever motion is chosen."""
    from geods_cli.obstacles.suite import preset

    shoe = settings_from_dict(preset(["obstacle=horseshoe", "motion=hybrid"]))
    assert (shoe.kernel.weight, shoe.kernel.epsilon, shoe.flat.damping) == (4.0, 0.85, 1.0)
    assert (shoe.rollout.duration, shoe.rollout.method, shoe.hybrid.level) == (120.0, "rk4", 0.02)
    ball = settings_from_dict(preset(["motion=hybrid"]))
    assert (ball.obstacle.shape, ball.kernel.weight, ball.rollout.duration) == ("ball", 2.0, 60.0)
    user = settings_from_dict(preset(["obstacle=semicircle", "motion=hybrid", "kernel.weight=3"]))
    assert user.kernel.weight == 3.0  # the command line wins over both


def test_every_suite_entry_builds_valid_settings():
    for name, entry in SUITE.items():
        if entry.needs_run:
            s = suite_settings(name, arm2_run="some/run", motion="first")
            assert s.field == "some/run"
        else:
            s = suite_settings(name)
        assert s.name == name


def test_modifier_presets_are_valid():
    from geods_cli.obstacles.suite import preset

    names = sorted(p.stem for p in (CONF / "modifier").glob("*.yaml"))
    assert names == ["bump", "dissipation", "none"]
    for name in names:
        extra = ["motion=second_velocity", "dissipation.reference=a/run"] if name == "dissipation" else []
        settings_from_dict(preset([f"modifier={name}", *extra]))


def test_the_readme_hybrid_command_is_the_suite_row():
    """`geods obstacles obstacle=semicircle motion=hybrid` runs exactly the suite's semicircle_hybrid row."""
    from geods_cli.obstacles.suite import preset

    typed = settings_from_dict(preset(["field=flat", "obstacle=semicircle", "method=direct", "motion=hybrid"]))
    suite = suite_settings("semicircle_hybrid")
    assert typed == dataclasses.replace(suite, name=typed.name)


def test_suite_results_page_holds_the_scenario_table(tmp_path):
    from geods_cli.obstacles.task import results_page

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "scenarios.md").write_text("| scenario | reached |\n|---|---|\n| ball | 32/32 |\n")
    page = results_page(tmp_path / "run", tmp_path / "docs", "geods reproduce tables=[obstacles]").read_text()
    assert page.startswith("<!-- written by: geods reproduce tables=[obstacles]") and "# Obstacles results" in page
    assert "| ball | 32/32 |" in page and "Machine: " in page


def test_a_trained_first_order_field_runs_deployed_unless_deploy_none():
    """deploy=auto wraps a trained first-order field (and its obstacle-free twin) in the speed floor;
    deploy=none and the flat field keep the system as built."""
    import torch

    from geods_cli.dynamics import FirstOrderDS, SPDMatrix
    from geods_cli.dynamics.deployed import SpeedFloor
    from geods_cli.geometry import PsiMLP
    from geods_cli.obstacles.runner import build_scenario

    torch.manual_seed(0)
    trained = FirstOrderDS(PsiMLP(2, (8, 8)), SPDMatrix(2))
    auto = build_scenario(settings_from_dict({"plots": {"enabled": False}}), trained)
    assert isinstance(auto.system, SpeedFloor) and isinstance(auto.free, SpeedFloor)
    assert auto.system.floor == 0.02
    plain = build_scenario(settings_from_dict({"deploy": {"form": "none"}}), trained)
    assert not isinstance(plain.system, SpeedFloor)
    flat = build_scenario(settings_from_dict({}))
    assert not isinstance(flat.system, SpeedFloor)


def test_a_deployed_scenario_draws_its_figures(tmp_path):
    """A trained first-order field under its speed floor (the default) runs and draws its figures
    (they unwrap the deployed form to reach the manifold)."""
    import torch

    from geods_cli.dynamics import FirstOrderDS, SPDMatrix
    from geods_cli.geometry import PsiMLP
    from geods_cli.obstacles.runner import run_obstacles

    torch.manual_seed(0)
    s = settings_from_dict({"plots": {"resolution": 8, "formats": ["png"]}, "rollout": {"duration": 2.0},
                            "starts": {"count": 4}})
    metrics = run_obstacles(s, tmp_path, FirstOrderDS(PsiMLP(2, (8, 8)), SPDMatrix(2)))
    assert metrics["n_starts"] >= 2
    figures = list((tmp_path / "figures").glob("*"))
    assert figures and all(p.suffix == ".png" for p in figures)
    assert "deployed with speed floor (rho 0.02)" in (tmp_path / "summary.md").read_text()


def test_a_trained_second_order_field_is_steered_toward_its_first_order_model(data_root, workdir):
    """deploy=auto: a second-order run with a first-order model (its warm start) runs, for the
    second-order motions, with directional dissipation toward that model deformed by the same kernels,
    and the obstacle-free twin toward the undeformed one; deploy=none and a run without a first-order
    model keep the system as built."""
    from geods_cli.commands import run_command
    from geods_cli.dynamics.deployed import DirectionalDissipation
    from geods_cli.dynamics.modifiers import HybridDS
    from geods_cli.obstacles.runner import build_scenario

    tiny = [f"data.root={data_root}", "data.n_points=80", "model.psi.hidden=[8,8]", "train.max_epochs=15",
            "train.checkpoint_every=0", "model=second_order"]
    warm = run_command("train", [*tiny, "train.warm_start=true"])
    alone = run_command("train", [*tiny, "train.warm_start=false"])
    base = {"field": str(warm), "motion": "second_velocity", "plots": {"enabled": False}}
    auto = build_scenario(settings_from_dict(base))
    assert isinstance(auto.system, DirectionalDissipation) and isinstance(auto.free, DirectionalDissipation)
    assert "directional" in auto.deployed
    assert auto.system.reference.embedding is not auto.free.reference.embedding  # the deformed reference
    hybrid = build_scenario(settings_from_dict({**base, "motion": "hybrid"}))  # the hybrid field steered alike
    assert isinstance(hybrid.system, DirectionalDissipation) and isinstance(hybrid.system.base, HybridDS)
    for other in ({**base, "deploy": {"form": "none"}}, {**base, "field": str(alone)},
                  {**base, "motion": "geodesic", "starts": {"speed": 0.1}}):
        sc = build_scenario(settings_from_dict(other))
        assert not isinstance(sc.system, DirectionalDissipation) and sc.deployed == "none"


@pytest.mark.slow
def test_the_deployed_second_order_goes_round_the_ball_where_the_plain_one_enters(data_root, workdir):
    """A warm-started second order on arm2_demo1 with the ball preset's velocity-dependent deformation:
    deployed (steered toward its deformed first-order fit), no start enters and all reach x*; the plain
    second order does worse on both."""
    from geods_cli.commands import run_command

    run = run_command("train", [f"data.root={data_root}", "model=second_order", "data.n_points=200",
                                "model.psi.hidden=[16,16]"])
    m = {d: json.loads((run_command("obstacles", [f"field={run}", "motion=second_velocity", "obstacle=ball",
                                                  f"deploy={d}"]) / "metrics.json").read_text())
         for d in ("default", "none")}
    assert m["default"]["penetrated"] == 0.0 and m["default"]["reached"] == 1.0, m["default"]
    assert m["none"]["penetrated"] > 0.0 or m["none"]["reached"] < 1.0, m["none"]


def test_the_yaml_restates_the_dataclass_defaults():
    """Every value conf/obstacles.yaml restates is the settings dataclass's default, so `geods
    obstacles` and ObstacleSettings() from Python run by the same rules (one set of defaults)."""
    import yaml

    from geods_cli.obstacles.settings import ObstacleSettings, settings_to_dict

    restated = yaml.safe_load((Path(__file__).parents[2] / "conf" / "obstacles.yaml").read_text())
    defaults = settings_to_dict(ObstacleSettings())
    drift = []

    def walk(given, default, where=""):
        for key, value in given.items():
            if key not in default:
                continue  # command keys (run_dir, suite, ...) and Hydra's defaults list
            if isinstance(value, dict) and isinstance(default[key], dict):
                walk(value, default[key], f"{where}{key}.")
            elif value != default[key]:
                drift.append(f"{where}{key}: yaml {value!r}, dataclass {default[key]!r}")

    walk(restated, defaults)
    assert not drift, "; ".join(drift)
