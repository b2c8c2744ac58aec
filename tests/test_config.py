"""Every option of every command is checked before any work starts (:func:`geods_cli.config.typed`).

The typed settings of each command are walked field by field: every number must declare its
range on its type (or be listed in :data:`UNBOUNDED` with the reason), every declared range
refuses a value just outside it, every ``Literal`` choice refuses a value it does not offer, every
level refuses an unknown key — each with one line naming the key — and every command's defaults
(the dataclasses' and the composed ``conf/<command>.yaml``) validate.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Annotated, Any, Literal, Union

import pytest
from annotated_types import Ge, Gt, Interval, Le, Lt
from typer.testing import CliRunner

from geods_cli.config import EvaluateConfig, GenerateConfig, TrainConfig, to_dict, typed
from geods_cli.errors import ConfigError
from geods_cli.export import ExportConfig
from geods_cli.obstacles.settings import ObstacleSettings
from geods_cli.robot.settings import SimulateSettings
from geods_cli.robot.task import SimulateConfig
from geods_cli.tables.schema import ReproduceConfig

SCHEMAS = {
    "generate": GenerateConfig,
    "train": TrainConfig,
    "evaluate": EvaluateConfig,
    "obstacles": ObstacleSettings,
    "simulate": SimulateConfig,
    "simulate sim.*": SimulateSettings,  # the settings simulate's protocol and sim keys give, checked as the task starts
    "reproduce": ReproduceConfig,         # also ``geods lasa`` (the same schema, tables=[lasa])
    "export": ExportConfig,
}

UNBOUNDED = {
    # coordinates and directions: any real
    "FlatFieldSettings.attractor": "a point of the chart",
    "ObstacleSpec.center": "a point of the chart",
    "ObstacleSpec.centers": "points of the chart",
    "ObstacleSpec.facing": "an angle in degrees (any direction) or 'attractor'",
    "ObstacleSpec.on_demo": "[demonstration index, arc-length fraction], checked against the run",
    "StartSettings.lower": "a corner of the start box",
    "StartSettings.upper": "a corner of the start box",
    "StartSettings.points": "points of the chart",
    "PlotSettings.lower": "a corner of the plot box",
    "PlotSettings.upper": "a corner of the plot box",
    "SimulateSettings.attractor": "a point of the robot frame",
    "SimulateSettings.task_offset": "a shift of the task (any direction)",
    "PushSettings.force": "a force vector (any direction)",
    "ObstacleSettings.center": "a point in DS coordinates",  # (the robot's obstacle, robot/settings.py)
    "WorldSettings.gravity": "signed, along world z",
    # a damping where a value <= 0 means critically damped (2√k): every real is valid
    "OrientationSettings.damping": "<= 0: critically damped",
    "QPIDSettings.posture_damping": "<= 0: critically damped",
}
"""Numeric fields with no range, ``Class.field`` → why every value is valid."""


# ------------------------------------------------------------------------------ walking the schemas

def _strip(tp):
    """(annotation without Annotated/Optional, its range metadata or {})."""
    bounds = {}
    if typing.get_origin(tp) is Annotated:
        bounds = _bounds(typing.get_args(tp)[1:])
        tp = typing.get_args(tp)[0]
    if typing.get_origin(tp) in (Union, types.UnionType):
        members = [m for m in typing.get_args(tp) if m is not type(None)]
        if len(members) == 1:
            return _strip(members[0])
    return tp, bounds


def _bounds(metadata) -> dict:
    out = {}
    for m in metadata:
        if isinstance(m, (Gt, Ge, Lt, Le, Interval)):
            out.update({k: getattr(m, k) for k in ("gt", "ge", "lt", "le") if getattr(m, k, None) is not None})
    return out


def _is_number(tp) -> bool:
    return tp in (int, float)


def _leaves(schema: type, path: str = ""):
    """(dotted key, ``Class.field``, kind, payload) of every leaf worth checking in ``schema``:
    kind ``number`` (payload: (type, bounds)), ``numbers`` (a list/tuple of them), ``choice``
    (payload: the choices, a list of them when ``many``), ``union`` (a number or something else),
    and ``node`` for every nested dataclass (payload: the dataclass)."""
    yield path, schema.__name__, "node", schema
    hints = typing.get_type_hints(schema, include_extras=True)
    for f in dataclasses.fields(schema):
        key, name = f"{path}.{f.name}" if path else f.name, f"{schema.__name__}.{f.name}"
        tp, bounds = _strip(hints[f.name])
        origin = typing.get_origin(tp)
        if dataclasses.is_dataclass(tp):
            yield from _leaves(tp, key)
        elif _is_number(tp):
            yield key, name, "number", (tp, bounds)
        elif origin is Literal:
            yield key, name, "choice", typing.get_args(tp)
        elif origin in (list, tuple):
            items = [_strip(a) for a in typing.get_args(tp) if a is not Ellipsis]
            if all(_is_number(t) for t, _ in items):
                yield key, name, "numbers", items[0]
            elif all(typing.get_origin(t) is Literal for t, _ in items):
                yield key, name, "many", typing.get_args(items[0][0])
            elif any(typing.get_origin(t) in (list, tuple) for t, _ in items):
                yield key, name, "nested numbers", None  # lists of points
        elif origin in (Union, types.UnionType) and any(_is_number(_strip(m)[0]) for m in typing.get_args(tp)):
            yield key, name, "union", None


def _nest(key: str, value: Any) -> dict:
    """``a.b.c`` = value as nested dicts."""
    out: Any = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def _outside(tp: type, bounds: dict):
    """A value just outside ``bounds``."""
    if "gt" in bounds:
        return tp(bounds["gt"])
    if "ge" in bounds:
        return tp(bounds["ge"] - 1)
    if "lt" in bounds:
        return tp(bounds["lt"])
    return tp(bounds["le"] + 1)


ALL = [(command, *leaf) for command, schema in SCHEMAS.items() for leaf in _leaves(schema)]


def _one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg


# ------------------------------------------------------------------------------ the checks

def test_every_number_declares_its_range():
    """A new numeric option cannot skip the check: it declares a range on its type, or is listed
    in UNBOUNDED with the reason."""
    unbounded = sorted({name for _, _, name, kind, payload in ALL
                        if (kind in ("number", "numbers") and not payload[1])
                        or kind in ("union", "nested numbers")} - set(UNBOUNDED))
    assert not unbounded, f"numeric options without a declared range: {unbounded}"
    listed = {name for _, _, name, _, _ in ALL}
    assert not set(UNBOUNDED) - listed, "UNBOUNDED names options that no longer exist"


@pytest.mark.parametrize("command,key,name,kind,payload",
                         [a for a in ALL if a[3] in ("number", "numbers") and a[4][1]],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_a_value_out_of_range_is_refused_in_one_line(command, key, name, kind, payload):
    tp, bounds = payload
    bad = _outside(tp, bounds)
    value = [bad] if kind == "numbers" else bad
    with pytest.raises(ConfigError) as err:
        typed(SCHEMAS[command], _nest(key, value))
    shown = f"{key}[0]" if kind == "numbers" else key
    msg = _one_line(err)
    assert msg.startswith(f"{shown} = {bad!r} is out of range (must be "), msg


@pytest.mark.parametrize("command,key,name,kind,payload", [a for a in ALL if a[3] in ("choice", "many")],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_a_value_outside_the_choices_is_refused_in_one_line(command, key, name, kind, payload):
    value = ["no-such-choice"] if kind == "many" else "no-such-choice"
    with pytest.raises(ConfigError) as err:
        typed(SCHEMAS[command], _nest(key, value))
    shown = f"{key}[0]" if kind == "many" else key
    assert _one_line(err).startswith(f"{shown} = 'no-such-choice' is not one of {', '.join(payload)}")


@pytest.mark.parametrize("command,key", [(a[0], a[1]) for a in ALL if a[3] == "node"],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_an_unknown_key_is_refused_in_one_line(command, key):
    bogus = f"{key}.no_such_key" if key else "no_such_key"
    with pytest.raises(ConfigError) as err:
        typed(SCHEMAS[command], _nest(bogus, 1))
    assert _one_line(err).startswith(f"unknown key {bogus}; the keys ")


def test_a_wrong_type_names_the_key_and_the_type():
    for schema, data, msg in [
        (TrainConfig, {"seed": "abc"}, "seed = 'abc' is not an integer"),
        (TrainConfig, {"train": {"max_epochs": 1.5}}, "train.max_epochs = 1.5 is not an integer"),
        (TrainConfig, {"train": {"grad_clip": "x"}}, "train.grad_clip = 'x' is not a number or null"),
        (TrainConfig, {"model": "big"}, "model = 'big' is not a mapping"),
        (ObstacleSettings, {"plots": {"enabled": "maybe"}}, "plots.enabled = 'maybe' is not true or false"),
        (ReproduceConfig, {"evaluation": {"rows": {"a": "dataset=x"}}}, "evaluation.rows.a = 'dataset=x' is not a list"),
    ]:
        with pytest.raises(ConfigError) as err:
            typed(schema, data)
        assert _one_line(err) == msg


def test_the_defaults_of_every_schema_validate():
    for schema in SCHEMAS.values():
        default = schema(run="x") if schema in (EvaluateConfig, SimulateConfig, ExportConfig) else schema()
        assert typed(schema, to_dict(default)) == default
    assert typed(TrainConfig, {}) == TrainConfig()
    with pytest.raises(ConfigError, match=r"^run is not set; pass run=<value>$"):
        typed(EvaluateConfig, {})


@pytest.mark.parametrize("command,overrides", [
    ("generate", []), ("train", []), ("evaluate", ["run=x"]), ("obstacles", []), ("simulate", ["run=x"]),
    ("reproduce", []), ("reproduce", ["profile=quick"]), ("lasa", []), ("lasa", ["profile=quick"]),
    ("export", ["run=x"]),
    ("simulate", ["run=x", "protocol=paper"]),  # a key, not the name of a config group
])
def test_every_command_composes_and_validates_with_its_defaults(command, overrides):
    from omegaconf import OmegaConf

    from geods_cli.compose import compose
    from geods_cli.obstacles.settings import settings_from_dict
    from geods_cli.robot.task import simulate_settings
    from geods_cli.tables.schema import check_reproduce

    cfg = compose(command, overrides)
    schema = {"obstacles": ObstacleSettings, "lasa": ReproduceConfig}.get(command, SCHEMAS.get(command))
    if command == "obstacles":  # the scenario keys (the command-level ones are the task's)
        settings_from_dict({k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if v is not None})
        return
    typed_cfg = typed(schema, cfg)
    if command == "simulate":
        for controller in ("operational_space", "qp_ik", "qp_id"):
            for protocol in ("geods", "paper"):
                simulate_settings(dataclasses.replace(typed_cfg, controller=controller, protocol=protocol))
    if schema is ReproduceConfig:
        check_reproduce(typed_cfg)


def test_simulate_names_the_sim_keys():
    """The sim keys are SimulateSettings' own, each optional (null: the protocol's value), checked
    when the command is composed; the protocol's settings with them on top are checked again by
    the rules between fields when the task starts."""
    from geods_cli.robot.task import SimOverrides, simulate_settings

    with pytest.raises(ConfigError) as err:
        typed(SimulateConfig, {"run": "x", "sim": {"timeout": -1.0, "push": {"force": None}}})
    assert _one_line(err) == "sim.timeout = -1.0 is out of range (must be > 0)"
    with pytest.raises(ConfigError) as err:
        typed(SimulateConfig, {"run": "x", "sim": {"controller": {"qp_ik": {"kp": [1.0, -2.0]}}}})
    assert _one_line(err) == "sim.controller.qp_ik.kp[1] = -2.0 is out of range (must be >= 0)"
    cfg = typed(SimulateConfig, {"run": "x", "protocol": "paper", "controller": "qp_ik",
                                 "sim": {"timeout": 5, "controller": {"qp_ik": {"slack_weight": 100}}}})
    assert isinstance(cfg.sim, SimOverrides) and cfg.sim.timeout == 5.0 and cfg.sim.start is None
    s = simulate_settings(cfg)
    paper = SimulateSettings.paper("qp_ik")
    assert s.timeout == 5.0 and s.controller.qp_ik.slack_weight == 100.0  # the keys given
    assert s.switch_distance == paper.switch_distance and s.approach == "linear"  # the rest: the protocol's
    assert simulate_settings(SimulateConfig(run="x")) == SimulateSettings()  # geods: the dataclass defaults


def test_the_simulate_yaml_restates_only_the_dataclass_defaults():
    """conf/simulate.yaml composes to SimulateConfig's defaults (its deploy group to the robot
    preset the dataclass holds), every sim key null: the protocol's settings decide."""
    from geods_cli.compose import compose
    from geods_cli.robot.task import SimOverrides

    cfg = typed(SimulateConfig, compose("simulate", ["run=x"]))
    assert cfg == SimulateConfig(run="x") and cfg.sim == SimOverrides()


# ------------------------------------------------------------------------------ the command line

@pytest.mark.parametrize("override,message", [
    ("train.lr=-1", "train.lr = -1 is out of range (must be > 0)"),
    ("train.max_epochs=0", "train.max_epochs = 0 is out of range (must be >= 1)"),
])
def test_geods_train_refuses_a_bad_option_before_any_run_directory(workdir, override, message):
    from geods_cli.cli import app

    target = workdir / "never"
    res = CliRunner().invoke(app, ["train", override, f"run_dir={target}"])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert lines == [f"geods train: error: {message}"], res.stderr
    assert "Traceback" not in res.stdout + res.stderr
    assert not target.exists() and not (workdir / "runs").exists()


def test_the_default_training_is_the_dataclass_defaults_and_paper_differs_only_on_purpose():
    """One source per default: conf/train/fast.yaml (geods train's default) restates TrainSettings'
    defaults key for key, so training.fit from Python and geods train train by the same rules; the
    paper preset differs from it in exactly the stall rule, the iterate kept and the warm start."""
    from dataclasses import asdict

    from omegaconf import OmegaConf

    from geods_cli.compose import compose
    from geods_cli.config import TrainSettings

    train = lambda *over: OmegaConf.to_container(compose("train", list(over)).train)  # noqa: E731
    assert train() == asdict(TrainSettings())
    paper = train("train=paper")
    assert {k for k in paper if paper[k] != asdict(TrainSettings())[k]} == {"stall_window", "keep_best", "warm_start"}
    assert (paper["stall_window"], paper["keep_best"], paper["warm_start"]) == (None, False, False)


#: Base-file keys that are presets on purpose, not defaults: (command, dotted key) → why.
BASE_PRESETS = {
    ("lasa", "tables"): "geods lasa is geods reproduce with the LASA table alone",
    ("lasa", "name"): "the LASA run's folder tag",
}


def _base_yaml_drift(command: str) -> list[str]:
    """The leaves of conf/<command>.yaml (its own keys, not its groups') that are no field of the
    command's dataclass, or that differ from the dataclass default."""
    from pathlib import Path

    import yaml

    from geods_cli.compose import CONF_DIR

    raw = yaml.safe_load(Path(CONF_DIR, f"{command}.yaml").read_text()) or {}
    raw = {k: v for k, v in raw.items() if k not in ("defaults", "hydra")}
    schema = {"lasa": ReproduceConfig}.get(command, SCHEMAS.get(command))
    if command == "obstacles":  # the command's keys and the scenario settings: one dataclass (ObstaclesCommand)
        from geods_cli.obstacles.task import SCHEMA as schema
    default = schema(run="???") if "run" in {f.name for f in dataclasses.fields(schema)} else schema()
    drift = []

    def walk(node: dict, ref: dict, where: str) -> None:
        for key, value in node.items():
            name = f"{where}{key}"
            if (command, name) in BASE_PRESETS:
                continue
            if key not in ref:
                drift.append(f"{name}: no field of {schema.__name__}")
            elif isinstance(value, dict) and isinstance(ref[key], dict):
                walk(value, ref[key], name + ".")
            elif value != ref[key] and not (isinstance(value, list) and list(ref[key] or []) == value):
                drift.append(f"{name}: yaml {value!r}, dataclass {ref[key]!r}")

    walk(raw, to_dict(default), "")
    return drift


@pytest.mark.parametrize("command", ["generate", "train", "evaluate", "export", "obstacles", "simulate", "reproduce",
                                     "lasa"])
def test_a_base_yaml_restates_only_the_dataclass_defaults(command):
    """One source per default: every key conf/<command>.yaml sets is a field of the command's
    dataclass, with the dataclass's default as its value (the dataclasses carry Literal and
    Annotated types, which OmegaConf's structured configs cannot hold, so the YAML is checked
    against them here instead); a value that differs on purpose is listed in BASE_PRESETS."""
    assert not _base_yaml_drift(command), _base_yaml_drift(command)


def _group_options():
    from geods_cli.compose import CONF_DIR

    out = []
    for group, command, extra in (("model", "train", []), ("train", "train", []), ("experiment", "train", []),
                                  ("eval", "evaluate", ["run=x"]), ("deploy", "evaluate", ["run=x"])):
        out += [(command, [f"{group}={p.stem}", *extra]) for p in sorted((CONF_DIR / group).glob("*.yaml"))]
    return out


@pytest.mark.parametrize("command,overrides", _group_options())
def test_every_preset_of_a_group_has_only_dataclass_keys(command, overrides):
    """Each option of the model, train, experiment, eval and deploy groups composes into its command
    and validates: a key that no dataclass field holds is refused (pydantic, extra keys forbidden)."""
    from geods_cli.compose import compose_typed

    compose_typed(SCHEMAS[command], command, overrides)
