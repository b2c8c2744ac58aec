"""Config boundary: settings_from_dict validates keys, types, choices and ranges; conf/obstacles.yaml is valid."""

from pathlib import Path

import pytest
import yaml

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


def test_shipped_yaml_is_valid_for_every_obstacle_group():
    primary = yaml.safe_load((CONF / "obstacles.yaml").read_text())
    # `defaults` and the command-level keys (run_dir, suite, arm2_run) are ignored
    groups = sorted(p.stem for p in (CONF / "obstacle").glob("*.yaml"))
    assert {"ball", "semicircle", "horseshoe", "square", "custom"} <= set(groups)
    for name in groups:
        d = dict(primary, obstacle=yaml.safe_load((CONF / "obstacle" / f"{name}.yaml").read_text()))
        s = settings_from_dict(d)
        assert s.obstacle.shape in ("ball", "semicircle", "horseshoe", "square", "custom")


def test_every_suite_entry_builds_valid_settings():
    for name, entry in SUITE.items():
        if entry.needs_run:
            s = suite_settings(name, arm2_run="some/run", motion="first")
            assert s.field == "some/run"
        else:
            s = suite_settings(name)
        assert s.name == name


def _merge(a, b):
    out = dict(a)
    for k, v in (b or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def test_modifier_presets_are_valid():
    primary = yaml.safe_load((CONF / "obstacles.yaml").read_text())
    primary["obstacle"] = yaml.safe_load((CONF / "obstacle" / "semicircle.yaml").read_text())
    names = sorted(p.stem for p in (CONF / "modifier").glob("*.yaml"))
    assert {"none", "velocity", "hybrid"} <= set(names)
    for name in names:
        preset = yaml.safe_load((CONF / "modifier" / f"{name}.yaml").read_text())
        d = _merge(primary, preset)
        if name == "dissipation":
            d = _merge(d, {"motion": "second_velocity", "dissipation": {"reference": "a/run"}})
        settings_from_dict(d)
    hyb = settings_from_dict(_merge(primary, yaml.safe_load((CONF / "modifier" / "hybrid.yaml").read_text())))
    suite = suite_settings("semicircle_hybrid")
    assert (hyb.motion, hyb.kernel, hyb.gate, hyb.hybrid, hyb.flat, hyb.obstacle) == (
        suite.motion, suite.kernel, suite.gate, suite.hybrid, suite.flat, suite.obstacle)


def test_suite_results_page_holds_the_scenario_table(tmp_path):
    from geods_cli.obstacles.task import _results_page

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "scenarios.md").write_text("| scenario | reached |\n|---|---|\n| ball | 32/32 |\n")
    page = _results_page(tmp_path / "run", tmp_path / "docs").read_text()
    assert page.startswith("<!-- written by: geods obstacles") and "# Obstacles results" in page
    assert "| ball | 32/32 |" in page and "Machine: " in page
