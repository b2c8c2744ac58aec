"""Typed configuration: the only place where Hydra/OmegaConf objects become Python objects.

Every command's settings are plain stdlib dataclasses whose field types carry the rules:
``typing.Literal`` for a choice, the range aliases below (:data:`Positive`, :data:`PositiveInt`,
:data:`OpenUnit`, ...) for a number. :func:`typed` turns a composed config (DictConfig or
dict) into an instance of such a schema and checks every key before any work starts: an unknown
key, a wrong type, a value out of range or not among the choices becomes one
:class:`~geods_cli.errors.ConfigError` line naming the key (dotted path), the value and what is
valid, e.g. ``train.lr = -1 is out of range (must be > 0)``. Rules between fields are small
explicit checks in the schema's ``__post_init__`` or in the command. Below this module no code
sees a ``DictConfig``.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from dataclasses import asdict, dataclass, field
from typing import Annotated, Any, Literal, Optional, Union

from annotated_types import Ge, Gt, Interval, Le, Lt
from omegaconf import DictConfig, ListConfig, OmegaConf
from pydantic import Discriminator
from omegaconf.errors import OmegaConfBaseException

from geods_cli.errors import ConfigError

# ------------------------------------------------------------------------------ field types

Positive = Annotated[float, Gt(0)]
"""A number > 0 (a step, a horizon, a radius, a learning rate)."""
NonNegative = Annotated[float, Ge(0)]
"""A number ≥ 0 (a gain or weight where 0 turns the term off)."""
PositiveInt = Annotated[int, Ge(1)]
"""A whole number ≥ 1 (a count, a width, an iteration budget)."""
NonNegativeInt = Annotated[int, Ge(0)]
"""A whole number ≥ 0 (a seed, an index, a count where 0 means none)."""
OpenUnit = Annotated[float, Interval(gt=0, lt=1)]
"""A number strictly between 0 and 1 (a kernel value at its radius, a decay factor)."""
AboveOne = Annotated[float, Gt(1)]
"""A ratio > 1 (a factor over a reference that it must exceed)."""
Cosine = Annotated[float, Interval(ge=-1, le=1)]
"""A cosine, in [−1, 1]."""
Degrees = Annotated[float, Interval(ge=0, le=180)]
"""An angle between two directions, in degrees, in [0, 180]."""

MISSING = "???"
"""OmegaConf's mark of a mandatory value not given (``run: ???``)."""

# ------------------------------------------------------------------------------ geods generate / train / evaluate

SPDStructure = Literal["spherical", "diagonal", "full", "eigen"]
SPD_STRUCTURES = typing.get_args(SPDStructure)


@dataclass
class PsiConfig:
    hidden: list[PositiveInt] = field(default_factory=lambda: [64, 64])
    activation: Literal["tanh", "softplus", "sigmoid", "sin"] = "tanh"
    init: Literal["default", "near_zero"] = "default"
    n_out: PositiveInt = 1  # ψ: R^d -> R^n_out; n_out > 1 a wider embedding, G = I + JᵀJ (docs/findings.md §11)


@dataclass
class SPDConfig:
    structure: SPDStructure = "full"
    init: Optional[Positive] = 1.0    # the start init·I (null: the model's default)
    init_mode: Literal["fixed", "random", "descent"] = "fixed"
    # fixed: init·I | random: the authors' draw, eigenvalues init·e^u, u ~ U(0, 1) |
    # descent (K only): where the demonstrations descend ½x̃ᵀKx̃, det K = init^d
    learnable: bool = True


def _second_order_damping(damping: SPDConfig) -> None:
    if damping.init_mode == "descent":
        raise ConfigError("model.damping.init_mode=descent is for the stiffness only (D follows K: 2√K); "
                          "use fixed or random")


@dataclass
class FirstOrderConfig:
    """``model=first_order``: the gradient flow ẋ = −G⁻¹K(x − x*) on the graph of ψ."""

    kind: Literal["first_order"] = "first_order"
    psi: PsiConfig = field(default_factory=PsiConfig)
    stiffness: SPDConfig = field(default_factory=SPDConfig)


@dataclass
class SecondOrderConfig:
    """``model=second_order``: the damped oscillator ẍ = −G⁻¹(K(x − x*) + Dẋ) − Ξẋ on the graph of ψ
    (Theorem 1; ``damping_mode=euclidean``: the authors' code, Dẋ outside G⁻¹)."""

    kind: Literal["second_order"] = "second_order"
    psi: PsiConfig = field(default_factory=PsiConfig)
    stiffness: SPDConfig = field(default_factory=SPDConfig)
    damping: SPDConfig = field(default_factory=lambda: SPDConfig(init=None))  # init null: D = 2√K
    damping_mode: Literal["riemannian", "euclidean"] = "riemannian"

    def __post_init__(self) -> None:
        _second_order_damping(self.damping)


@dataclass
class FlowConfig:
    """``model=euclideanizing_flow``: the Euclideanizing Flows baseline, ẋ = −J_Φ(x)⁻¹(Φ(x) − Φ(x*)),
    Φ a chain of ``n_layers`` affine coupling layers on ``n_features`` random Fourier features."""

    kind: Literal["euclideanizing_flow"] = "euclideanizing_flow"
    variant: Literal["paper", "rana"] = "paper"
    n_layers: PositiveInt = 10
    n_features: PositiveInt = 200
    lengthscale: Positive = 1.5


@dataclass
class LatentFirstOrderConfig:
    """``model=latent_first_order``: the first order on the graph of ψ in learned coordinates
    y = Φ(x) (a coupling chain as the flow's, Φ(x*) = 0)."""

    kind: Literal["latent_first_order"] = "latent_first_order"
    n_layers: PositiveInt = 4
    n_features: PositiveInt = 64
    lengthscale: Positive = 1.5
    psi: PsiConfig = field(default_factory=lambda: PsiConfig(init="near_zero"))
    stiffness: SPDConfig = field(default_factory=SPDConfig)


@dataclass
class LatentSecondOrderConfig:
    """``model=latent_second_order``: the second order on the graph of ψ in learned coordinates."""

    kind: Literal["latent_second_order"] = "latent_second_order"
    n_layers: PositiveInt = 4
    n_features: PositiveInt = 64
    lengthscale: Positive = 1.5
    psi: PsiConfig = field(default_factory=lambda: PsiConfig(init="near_zero"))
    stiffness: SPDConfig = field(default_factory=SPDConfig)
    damping: SPDConfig = field(default_factory=lambda: SPDConfig(init=None))
    damping_mode: Literal["riemannian", "euclidean"] = "riemannian"

    def __post_init__(self) -> None:
        _second_order_damping(self.damping)


#: The config of each model kind (``model.kind``), one dataclass each.
MODEL_CONFIGS: dict[str, type] = {c.kind: c for c in (FirstOrderConfig, SecondOrderConfig, FlowConfig,
                                                        LatentFirstOrderConfig, LatentSecondOrderConfig)}
ModelConfig = Annotated[Union[FirstOrderConfig, SecondOrderConfig, FlowConfig, LatentFirstOrderConfig,
                              LatentSecondOrderConfig], Discriminator("kind")]
"""A model's config: the dataclass of its ``kind`` (:data:`MODEL_CONFIGS`)."""
DAMPED = (SecondOrderConfig, LatentSecondOrderConfig)
"""The model configs with a damping (the second orders)."""


def saved_train_config(raw: dict) -> dict:
    """A train run's saved config (``config.yaml`` as a dict) with its model config's keys of other
    kinds dropped: runs written when one config held every kind's fields carry them. A key that no
    kind has is kept, for :func:`typed` to refuse."""
    model = raw.get("model")
    if not isinstance(model, dict) or model.get("kind") not in MODEL_CONFIGS:
        return raw
    own = {f.name for f in dataclasses.fields(MODEL_CONFIGS[model["kind"]])}
    foreign = {f.name for c in MODEL_CONFIGS.values() for f in dataclasses.fields(c)} - own
    return {**raw, "model": {k: v for k, v in model.items() if k not in foreign}}


@dataclass
class TrainSettings:
    """How a model is fitted (geods_cli.training.fit). The defaults are ``geods train``'s (``train=fast``,
    conf/train/fast.yaml, which a test keeps equal to them): the paper's optimiser with the stall rule,
    the lowest-loss iterate and a second order's warm start. ``train=paper`` is the tables' budget:
    ``stall_window=None, keep_best=False, warm_start=False``."""

    lr: Positive = 1e-2
    weight_decay: NonNegative = 1e-6
    max_epochs: PositiveInt = 5000
    tol: NonNegative = 1e-10
    tol_patience: PositiveInt = 5
    plateau_factor: OpenUnit = 0.5
    plateau_patience: NonNegativeInt = 200
    plateau_threshold: NonNegative = 1e-3
    dtype: Literal["float32", "float64"] = "float32"
    checkpoint_every: NonNegativeInt = 500  # 0: only at the end
    divergence_factor: AboveOne = 1e6
    grad_clip: Optional[Positive] = None
    threads: Optional[NonNegativeInt] = None  # 0 or null: leave torch's thread count
    loss: Literal["mse", "smooth_l1"] = "mse"
    keep_best: bool = True  # return the lowest-training-loss iterate instead of the last (see training.py)
    # stop when the lowest loss improved by less than the fraction stall_improvement over the last
    # stall_window iterations (None: off, the paper's budget runs to max_epochs or tol)
    stall_window: Optional[PositiveInt] = 100
    stall_improvement: Annotated[float, Interval(ge=0, lt=1)] = 0.05
    # torch.compile the loss and its backward (inductor, artefacts cached on disk); eager with one
    # warning line where it cannot compile. Results equal eager's within float32 rounding.
    compile: bool = False
    # second order without init_from: first fit the first-order flow on the same psi and K (same settings),
    # then the second order from it (the paper's incremental learning, in one run)
    warm_start: bool = True


@dataclass
class DataConfig:
    root: str = "datasets"
    n_points: PositiveInt = 1000
    n_train: PositiveInt = 4
    split_seed: Optional[NonNegativeInt] = None
    split_index: Optional[NonNegativeInt] = None  # the k-th of the C(n, n_train) train sets (lexicographic) instead of the seeded split
    dataset_seed: Optional[NonNegativeInt] = None
    dt: Optional[Positive] = None
    settle_tail: Annotated[float, Interval(ge=0, lt=1)] = 0.0  # share of the path length retimed to rest (0: off)
    end_spread_warning: NonNegative = 0.1  # warn when the end points lie farther apart than this share of the data's extent
    timing: Literal["auto", "recorded", "retimed"] = "auto"  # auto: retime demonstrations that pause (data.timing.apply_timing)
    retime_gain: Positive = 1.0  # alpha (1/s) of the retimed speed min(alpha d, retime_speed)
    retime_speed: Optional[Positive] = None  # sigma_max; None: 0.9 x the median of the demonstrations' peak speeds
    length_scale: Optional[Positive] = None  # training units = length_scale x data units; None: auto (preprocess.auto_length_scale)


@dataclass
class TrainConfig:
    dataset: str = "arm2_demo1"
    seed: NonNegativeInt = 0
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=SecondOrderConfig)
    train: TrainSettings = field(default_factory=TrainSettings)
    # where the training starts (geods_cli.models.resolve_start): auto picks it from init_from, train.warm_start
    # and model.stiffness.init_mode; a run's config.yaml records the start it ran
    start: Literal["auto", "fresh", "descent", "from_run", "warm_start"] = "auto"
    init_from: Optional[str] = None
    resume: Optional[str] = None
    run_dir: Optional[str] = None
    name: str = ""

    @property
    def split_seed(self) -> int:
        return self.seed if self.data.split_seed is None else self.data.split_seed

    @property
    def dataset_seed(self) -> int:
        return self.seed if self.data.dataset_seed is None else self.data.dataset_seed


@dataclass(frozen=True)
class AttractorPull:
    """The parameters of ẋ = f(x) − w exp(−τ|x − x*|²)(x − x*): a linear pull toward the attractor
    that fades within ~1/√τ of it (the first-order analogue of the exponential dissipation near
    the attractor, docs/design.md §2.6), taken by
    :class:`~geods_cli.dynamics.deployed.PulledToAttractor` and its numpy face.

    It keeps global stability (V = ½(x − x*)ᵀK(x − x*): V̇ gains −w e (x − x*)ᵀK(x − x*) ≤ 0, e the
    exponential factor) and removes the slow directions a steep ψ leaves near x* (the flow along
    ∇ψ crawls at k/(1 + |∇ψ|²)).
    """

    weight: NonNegative = 0.0      # w (1/s); 0: off
    tau: Positive = 50.0           # τ (1/length²): in metres, e = 0.6 at 10 cm, 0.14 at 20 cm, 0.01 at 30 cm


@dataclass(frozen=True)
class DirectionalSpec:
    """Directional dissipation ẍ = f(x, ẋ) − λ_dir (ẋ/|ẋ| − f₁/|f₁|) of a second order toward its
    first-order model, with the options of
    :class:`~geods_cli.dynamics.deployed.DirectionalParams`, each scale relative to the training
    data (resolved by :func:`directional_params`). The defaults are the LASA table's deployed
    column: x* the only equilibrium at rest (the pull gate), V + κφ₁ a Lyapunov function (the
    descent budget), no blow-up (the cap)."""

    strength: NonNegative = 20.0      # lambda_dir (authors: 20 in simulation, 15 on the robot); 0: no directional term
    in_metric: bool = False           # the term inside G^-1 (the authors' code; dissipative) | as printed
    norm: Literal["euclidean", "metric"] = "euclidean"  # the unit vectors' length: Euclidean (printed) | the metric G's
    energy_cap: Optional[Positive] = 0.25    # x the data's largest energy V: above it the term may not raise V; null: off
    energy_floor: Optional[Positive] = None  # x the same: below it the term may not raise V either; null: off
    descent_budget: Optional[Positive] = 1.0  # kappa x (the data's largest V / f1's largest potential on the data); null: off
    speed_scale: Optional[Positive] = 0.1    # x the data's median speed: eps of x'/sqrt(|x'|^2 + eps^2); null: x'/|x'|
    gate_at_rest: Optional[Positive] = 1.0   # x speed_scale: the gate's speed (needs speed_scale); null: off
    gate_mode: Literal["push", "pull"] = "pull"  # pull: the pull against f1 at rest capped at half the push | push
    clamp: Positive = 1e-9                   # |x'| below it is clamped in x'/max(|x'|, clamp) (data units/s)
    reference_clamp: Optional[Positive] = None  # |f1| below it is clamped (null: clamp)

    @property
    def printed(self) -> bool:
        """The paper's printed term, with no option set."""
        return (not self.in_metric and self.norm == "euclidean" and self.energy_cap is None
                and self.energy_floor is None and self.descent_budget is None and self.speed_scale is None
                and self.gate_at_rest is None)


@dataclass(frozen=True)
class DeploySpec:
    """The deployed form of a trained system (the ``deploy`` config group, ``conf/deploy/``)."""

    form: Literal["auto", "none"] = "auto"  # auto: the terms below | none: the trained field
    speed_floor: Positive = 0.02            # rho: a first order never slower than rho |K(x - x*)| (the same paths)
    pull: AttractorPull = field(default_factory=AttractorPull)     # a first order's pull near x* (weight 0: off)
    directional: DirectionalSpec = field(default_factory=DirectionalSpec)  # a second order's steering
    reference: Optional[str] = None         # the first-order train run; null: init_from, else the warm start's fit


@dataclass
class EvalSettings:
    convention: Literal["paper_code", "paper_text"] = "paper_code"
    dt: Positive = 0.01
    horizon: Positive = 20.0
    substeps: PositiveInt = 1  # integrator steps per rollout sample (dt / substeps each; the path is still sampled every dt)
    figures: bool = True
    grid: PositiveInt = 25
    system: Literal["trained", "deployed"] = "trained"  # the test rollouts' system: as trained | its deployed form (deploy)
    # the grid-start check (geods_cli.stability): round(check_grid**(2/d))**d starts (check_grid² in 2-D, 125 for 10 in 3-D)
    # over the data box enlarged by check_margin,
    # reached when within check_tol x the data's extent of x* after check_horizon s; plain and deployed (0: off)
    check_grid: NonNegativeInt = 10
    check_margin: NonNegative = 0.3
    check_tol: Positive = 0.01
    check_horizon: Positive = 300.0


@dataclass
class EvaluateConfig:
    run: str = MISSING
    eval: EvalSettings = field(default_factory=EvalSettings)
    deploy: DeploySpec = field(default_factory=DeploySpec)  # the deployed form (eval.system=deployed and the grid check)
    run_dir: Optional[str] = None
    name: str = ""


@dataclass
class GenerateConfig:
    dataset: str = "arm2_reference"
    seed: NonNegativeInt = 0
    root: str = "datasets"
    overwrite: bool = False


# ------------------------------------------------------------------------------ the mechanism


def typed(schema: type, cfg: DictConfig | dict, prefix: str = "") -> Any:
    """Validate ``cfg`` against the dataclass ``schema`` and return an instance of it.

    Missing keys take the schema's defaults; numbers are converted to the declared type
    (``1`` → ``1.0`` for a float, a list → a tuple where a tuple is declared). ``prefix`` is
    put before every key named in a message (``sim`` for the ``sim.*`` settings of simulate).

    Raises
    ------
    ConfigError
        One line naming the first bad key: unknown, of a wrong type, out of its range, not one of
        its choices, or mandatory (``???``) and not given.
    """
    from pydantic import ValidationError

    data = _plain(cfg)
    try:
        (obj,) = _adapter(schema).validate_python((data,))
    except ValidationError as err:
        raise ConfigError(_message(schema, err.errors()[0], prefix)) from None
    _check_given(obj, prefix)
    return obj


@functools.lru_cache(maxsize=None)
def overlay(schema: type) -> type:
    """The schema of an overlay on the dataclass ``schema``: the same keys, each optional with
    default None (unset), a nested dataclass an overlay itself (default: an empty one), every
    value of the type (range, choices) ``schema`` declares. :func:`typed` checks an overlay like
    any config, before the base it goes on is known (a preset chosen at run time, e.g. simulate's
    protocol); :func:`set_leaves` puts it on that base; the defaults stay in ``schema`` alone.
    The class has ``schema``'s name, so messages and field names read as ``schema``'s; its repr
    says ``overlay[<schema>]``."""
    hints = _hints(schema)
    specs = []
    for f in dataclasses.fields(schema):
        tp, default = hints[f.name], field(default=None)
        if dataclasses.is_dataclass(_strip(tp)):
            tp = overlay(_strip(tp))
            default = field(default_factory=tp)  # an empty overlay: nothing set below it
        specs.append((f.name, Optional[tp], default))
    cls = dataclasses.make_dataclass(schema.__name__, specs)
    cls.__qualname__ = f"overlay[{schema.__qualname__}]"
    cls.__module__ = schema.__module__
    cls.__doc__ = f"An overlay on {schema.__name__}: its keys, each optional (None: unset)."
    return cls


def set_leaves(base: dict, over: Any) -> dict:
    """``base`` (a config as a dict) with the set (not None) leaves of ``over`` (an
    :func:`overlay` instance, or its dict) on top."""
    out = dict(base)
    for k, v in (asdict(over) if dataclasses.is_dataclass(over) else over).items():
        if isinstance(v, dict):
            out[k] = set_leaves(out[k] if isinstance(out.get(k), dict) else {}, v)
        elif v is not None:
            out[k] = v
    return out


def to_dict(obj: Any) -> dict:
    """A typed config back to a plain dict (for config.yaml)."""
    return asdict(obj)


@functools.lru_cache(maxsize=None)
def _adapter(schema: type):
    """pydantic's validator of ``schema``. The schema sits in a one-element tuple so that the
    settings below apply to it and to every dataclass nested in it (stdlib dataclasses take the
    configuration of what contains them): unknown keys refused, numbers accepted for strings."""
    from pydantic import ConfigDict, TypeAdapter

    return TypeAdapter(tuple[schema], config=ConfigDict(extra="forbid", coerce_numbers_to_str=True))


def _plain(cfg: Any) -> Any:
    if isinstance(cfg, (DictConfig, ListConfig)):
        try:
            return OmegaConf.to_container(cfg, resolve=True)
        except OmegaConfBaseException as err:
            head = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise ConfigError(f"invalid configuration: {head}; see conf/ for the valid keys and types") from None
    return cfg


def _check_given(obj: Any, prefix: str) -> None:
    """Refuse a mandatory string field left at ``???``."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = _join(prefix, f.name)
        if value == MISSING:
            raise ConfigError(f"{key} is not set; pass {key}=<value>")
        if dataclasses.is_dataclass(value):
            _check_given(value, key)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix and key and not key.startswith("[") else prefix + key


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


def _members(tp: Any) -> tuple:
    """The members of a union (``X | None`` → ``(X, NoneType)``), else ``(tp,)``."""
    return typing.get_args(tp) if typing.get_origin(tp) in (Union, types.UnionType) else (tp,)


def _strip(tp: Any) -> Any:
    """``tp`` without ``Annotated`` and without ``None`` in an ``Optional``."""
    if typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    members = [m for m in _members(tp) if m is not type(None)]
    return _strip(members[0]) if len(members) == 1 and len(_members(tp)) > 1 else tp


def _locate(schema: type, loc: tuple) -> tuple[str, Any, Optional[type]]:
    """Follow an error location through ``schema``: the dotted key, the annotation found there
    (None past the schema: an unknown key) and the dataclass that holds the last key."""
    key, tp, holder = "", schema, None
    for part in loc:
        inner = _strip(tp)
        origin = typing.get_origin(inner)
        if dataclasses.is_dataclass(inner):
            holder, tp = inner, _hints(inner).get(part)
            key = _join(key, str(part))
            if tp is None:
                break
        elif origin in (list, tuple) and isinstance(part, int):
            args = [a for a in typing.get_args(inner) if a is not Ellipsis]
            tp = args[part] if len(args) > 1 else args[0]
            key += f"[{part}]"
        elif origin is dict:
            tp = typing.get_args(inner)[1]
            key = _join(key, str(part))
        elif part in _tags(inner):  # a tagged union's member (a model's kind): the key stays
            tp = _tags(inner)[part]
        else:  # a plain union's member tags (or anything else): the key is reached
            break
    return key, tp, holder


def _tags(tp: Any) -> dict[str, type]:
    """``kind`` → member, for the dataclass members of the union ``tp`` that declare a ``kind``
    (a discriminated union, whose error locations name the member by it)."""
    return {f.default: m for m in _members(_strip(tp)) if dataclasses.is_dataclass(m)
            for f in dataclasses.fields(m) if f.name == "kind"}


def _bounds(tp: Any) -> dict[str, float]:
    """The range declared on ``tp`` (``Annotated`` metadata), as ``{'gt'|'ge'|'lt'|'le': bound}``."""
    for member in _members(tp):
        if typing.get_origin(member) is Annotated:
            out = {}
            for meta in typing.get_args(member)[1:]:
                if isinstance(meta, (Gt, Ge, Lt, Le, Interval)):
                    out.update({k: getattr(meta, k) for k in ("gt", "ge", "lt", "le")
                                if getattr(meta, k, None) is not None})
            if out:
                return out
    return {}


def _range_text(bounds: dict[str, float]) -> str:
    """``{'ge': 0, 'lt': 1}`` → ``in [0, 1)``; ``{'gt': 0}`` → ``> 0``."""
    lo = f"[{bounds['ge']:g}" if "ge" in bounds else f"({bounds['gt']:g}" if "gt" in bounds else ""
    hi = f"{bounds['le']:g}]" if "le" in bounds else f"{bounds['lt']:g})" if "lt" in bounds else ""
    if lo and hi:
        return f"in {lo}, {hi}"
    op = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    return " and ".join(f"{op[k]} {v:g}" for k, v in bounds.items())


def _describe(tp: Any) -> str:
    """What a value of annotation ``tp`` must be, in words."""
    if typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    if len(_members(tp)) > 1:
        return " or ".join(dict.fromkeys(_describe(m) for m in _members(tp)))  # each once (a model's kinds: a mapping)
    if typing.get_origin(tp) is Literal:
        choices = typing.get_args(tp)
        return repr(choices[0]) if len(choices) == 1 else "one of " + ", ".join(map(str, choices))
    origin = typing.get_origin(tp) or tp
    names = {type(None): "null", bool: "true or false", int: "an integer", float: "a number", str: "a string",
             list: "a list", tuple: "a list", dict: "a mapping"}
    return "a mapping" if dataclasses.is_dataclass(tp) else names.get(origin, getattr(tp, "__name__", str(tp)))


RANGE_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


def _message(schema: type, error: dict, prefix: str) -> str:
    """One line for pydantic's first error: the key, the value and what is valid."""
    key, tp, holder = _locate(schema, tuple(error["loc"])[1:])
    key = _join(prefix, key) or "the configuration"
    value = error.get("input")
    if tp is None or error["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
        known = ", ".join(f.name for f in dataclasses.fields(holder)) if holder else ""
        parent = key.rpartition(".")[0]
        return f"unknown key {key}; the keys of {parent} are {known}" if parent else f"unknown key {key}; the keys are {known}"
    if error["type"] in ("union_tag_invalid", "union_tag_not_found"):  # a model config's kind
        tag = error.get("ctx", {}).get("discriminator", "kind").strip("'")
        choices = ", ".join(_tags(tp))
        given = value.get(tag) if isinstance(value, dict) else None
        return (f"{_join(key, tag)} = {given!r} is not one of {choices}" if given is not None
                else f"{_join(key, tag)} is not set; choose one of {choices}")
    bounds = _bounds(tp)
    if error["type"] in RANGE_ERRORS and bounds:
        return f"{key} = {value!r} is out of range (must be {_range_text(bounds)})"
    if typing.get_origin(_strip(tp)) is Literal:
        choices = ", ".join(map(str, typing.get_args(_strip(tp))))
        return f"{key} = {value!r} is not one of {choices}" + (" (or null)" if type(None) in _members(tp) else "")
    if error["type"] in ("missing", "missing_argument"):
        if key.endswith("]"):  # an item of a fixed-length list
            return f"{key.rpartition('[')[0]} has too few values ({key} is missing)"
        return f"{key} is not set; pass {key}=<value>"
    if error["type"].endswith(("_type", "_parsing")) or error["type"] in ("int_from_float", "literal_error"):
        return f"{key} = {value!r} is not {_describe(tp)}"
    return f"{key} = {value!r} is refused: {error['msg']}"  # e.g. a list of the wrong length
