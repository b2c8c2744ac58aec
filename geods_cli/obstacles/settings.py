"""Typed settings of an obstacle scenario, and their validation from a plain dict.

The command line composes ``conf/obstacles.yaml`` with Hydra and hands the resolved plain dict to
:func:`settings_from_dict`; below that boundary only these frozen dataclasses are seen. Every
unknown key or ill-typed value raises :class:`~geods_cli.errors.ConfigError` with one line that
names the key (dotted path), what was given and what is expected.

Units: positions in the units of the field's chart (flat examples: the unit square of the
paper's figures; a trained field: its preprocessed data), times in seconds, angles in degrees.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from dataclasses import field as _field
from typing import Any, Union

from geods_cli.errors import ConfigError

__all__ = [
    "BumpSettings",
    "DissipationSettings",
    "FlatFieldSettings",
    "GateSettings",
    "HybridSettings",
    "KernelSettings",
    "MOTIONS",
    "MetricSettings",
    "ObstacleSettings",
    "ObstacleSpec",
    "PlotSettings",
    "RolloutSettings",
    "SHAPES",
    "START_KINDS",
    "StartSettings",
    "settings_from_dict",
    "settings_to_dict",
]

IGNORED_KEYS = ("defaults", "hydra", "run_dir", "suite", "arm2_run")
MOTIONS = ("first", "second_static", "second_velocity", "geodesic", "hybrid")
SHAPES = ("ball", "square", "semicircle", "horseshoe", "custom")
START_KINDS = ("ring", "grid", "demos", "list")
KERNEL_TYPES = ("gaussian", "bump")
METHODS = ("direct", "classical")


@dataclass(frozen=True)
class FlatFieldSettings:
    """The hand-made base field ``field=flat``: a linear DS in flat space.

    ``stiffness``/``damping`` are spherical (s·I); ``damping=None`` gives the critically damped
    D = 2√K. ``damping_mode`` is ``euclidean`` (the authors' code since Dec 2023, which their
    obstacle figures use) or ``riemannian`` (the paper's Theorem 1).
    """

    dim: int = 2
    stiffness: float = 1.0
    damping: float | None = None
    damping_mode: str = "euclidean"
    attractor: tuple[float, ...] = (0.0, 0.0)


@dataclass(frozen=True)
class ObstacleSpec:
    """One obstacle, as a set of discs (centres x̄_i, radii r_i) and the kernels placed on them.

    * ``ball``: one disc at ``center`` of radius ``radius``;
    * ``square``: ``points`` discs of radius ``radius`` on the boundary of a square of side
      ``size`` centred at ``center``;
    * ``semicircle`` / ``horseshoe``: ``points`` discs of radius ``radius`` on an arc of radius
      ``size`` about ``center``, of half-angle ``span`` degrees (default 90 / 135), whose convex
      side faces ``facing`` (``"attractor"`` or an angle in degrees), so the cavity opens away
      from the attractor;
    * ``custom``: discs at ``centers`` with ``radii`` (one radius or one per centre).

    ``on_demo = [index, fraction]`` (trained fields) moves ``center`` to the point at that
    fraction of the arc length of test demonstration ``index``.
    """

    shape: str = "ball"
    center: tuple[float, ...] = (-0.5, 0.0)
    radius: float = 0.1
    size: float = 0.2
    points: int = 50
    span: float | None = None
    facing: str | float = "attractor"
    centers: list[list[float]] | None = None
    radii: list[float] | None = None
    on_demo: list[float] | None = None


@dataclass(frozen=True)
class KernelSettings:
    """The deformation placed on each disc.

    ``gaussian``: σ = sqrt(−r_k²/(2 ln ε)) with r_k = ``radius_scale`` × disc radius;
    ``bump``: compact support of radius ``support_scale`` × disc radius. ``weight`` is η_i
    (the kernel height, in chart units), the same for every disc.
    """

    type: str = "gaussian"
    weight: float = 2.0
    epsilon: float = 0.5
    radius_scale: float = 1.0
    support_scale: float = 2.0


@dataclass(frozen=True)
class GateSettings:
    """Velocity gate s_i = S_τ(cos∠(ẋ, x̄_i − x) − cos θ_ref) (``second_velocity``, ``hybrid``)."""

    tau: float = 50.0
    cos_ref: float = 0.0


@dataclass(frozen=True)
class HybridSettings:
    """Switch S = 1/(1 + exp(τ (ψ̄_S/η − level))) of the hybrid geodesic/harmonic field.

    ``cos_ref`` gives the switch its own approach cone (null: the deformation's gates); see
    :class:`~geods_cli.dynamics.modifiers.HybridDS`.
    """

    tau: float = 50.0
    level: float = 0.1
    cos_ref: float | None = None


@dataclass(frozen=True)
class DissipationSettings:
    """Extra dissipation for second-order motions (0 disables a term).

    ``directional`` is λ_dir and needs ``reference``: the run directory of a trained first-order
    model of the same task (authors: λ 20, robot 15); ``in_metric`` puts it inside G⁻¹ (the
    authors' code; dissipative) instead of as printed, ``norm="metric"`` makes its unit vectors
    unit in G (dissipative too); ``speed_scale`` ε (data units per second) smooths the velocity's
    unit vector to ẋ/sqrt(|ẋ|² + ε²), so that no state is held at rest by the term's friction
    (:class:`~geods_cli.dynamics.modifiers.DirectionalDissipation`); ``gate_at_rest`` (a multiple of
    ``speed_scale``, the gate's speed) removes at rest the push's uphill part along K(x − x*)
    (``gate_mode="push"``) or caps the base's pull against f₁ at half the push (``"pull"``), so that x* is the only
    equilibrium; ``exponential`` is λ_exp with
    ``exponential_tau`` τ (authors: 150 and 50).
    """

    directional: float = 0.0
    reference: str | None = None
    in_metric: bool = False
    norm: str = "euclidean"
    speed_scale: float | None = None
    gate_at_rest: float | None = None
    gate_mode: str = "push"
    exponential: float = 0.0
    exponential_tau: float = 50.0


@dataclass(frozen=True)
class BumpSettings:
    """ψ_b = α(x)ψ: flatten a trained ψ beyond ``radius`` from its training positions."""

    enabled: bool = False
    radius: float = 0.5
    neighbours: int = 1
    max_points: int = 4000


@dataclass(frozen=True)
class StartSettings:
    """Initial states.

    * ``ring``: ``count`` starts on an arc of radius ``radius`` about the obstacle centre, of
      half-width ``half_angle`` degrees about the ray from the obstacle away from the attractor,
      one per equal sector at a seeded random angle within it;
    * ``grid``: a ``count``-point grid (⌈√count⌉ per side, first ``count`` kept) in the box
      ``lower``..``upper``, points inside an obstacle dropped;
    * ``demos``: the first states of the test demonstrations (trained field), cycled with
      seeded Gaussian ``jitter`` until ``count`` starts (``count = 0``: exactly the demos);
    * ``list``: the explicit ``points``.

    Initial velocity: ``speed`` toward the attractor (0: at rest; the geodesic motion needs > 0).
    First-order starts within ``exclude_angle`` degrees of the obstacle–attractor axis are reported
    separately (a gradient flow aimed at the centre cannot be deflected).
    """

    kind: str = "ring"
    count: int = 32
    radius: float = 0.5
    half_angle: float = 30.0
    lower: tuple[float, ...] = (-1.0, -1.0)
    upper: tuple[float, ...] = (1.0, 1.0)
    points: list[list[float]] | None = None
    jitter: float = 0.0
    speed: float = 0.0
    exclude_angle: float = 2.0


@dataclass(frozen=True)
class RolloutSettings:
    """Integration: ``duration`` seconds at step ``dt`` with ``method`` (see dynamics.integrate)."""

    dt: float = 0.01
    duration: float = 20.0
    method: str = "semi_implicit"


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds of the per-start metrics.

    reached: |x(T) − x*| < ``tolerance``; stagnated: the speed stays below ``stagnation_speed``
    for at least ``stagnation_time`` seconds in total while farther than ``stagnation_distance``
    from the attractor.
    """

    tolerance: float = 0.02
    stagnation_speed: float = 0.02
    stagnation_time: float = 1.0
    stagnation_distance: float = 0.05


@dataclass(frozen=True)
class PlotSettings:
    """Figures (2-D fields only): each in every format of ``formats``."""

    enabled: bool = True
    formats: tuple[str, ...] = ("png", "pdf")
    resolution: int = 60
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ObstacleSettings:
    """One obstacle scenario (``geods obstacles``).

    ``field`` is ``"flat"`` (see ``flat``) or the directory of a trained run; ``motion`` is one of
    :data:`MOTIONS` (``first`` needs a first-order field, the others a second-order one);
    ``method`` is ``direct`` (ψ̂ = ψ + Σ η_i k) or ``classical`` (ambient obstacle metric).
    """

    name: str = "scenario"
    seed: int = 0
    field: str = "flat"
    motion: str = "first"
    method: str = "direct"
    flat: FlatFieldSettings = _field(default_factory=FlatFieldSettings)
    obstacle: ObstacleSpec = _field(default_factory=ObstacleSpec)
    kernel: KernelSettings = _field(default_factory=KernelSettings)
    gate: GateSettings = _field(default_factory=GateSettings)
    hybrid: HybridSettings = _field(default_factory=HybridSettings)
    dissipation: DissipationSettings = _field(default_factory=DissipationSettings)
    bump: BumpSettings = _field(default_factory=BumpSettings)
    starts: StartSettings = _field(default_factory=StartSettings)
    rollout: RolloutSettings = _field(default_factory=RolloutSettings)
    metrics: MetricSettings = _field(default_factory=MetricSettings)
    plots: PlotSettings = _field(default_factory=PlotSettings)

    def __post_init__(self) -> None:
        _choice("motion", self.motion, MOTIONS)
        _choice("method", self.method, METHODS)
        _choice("obstacle.shape", self.obstacle.shape, SHAPES)
        _choice("starts.kind", self.starts.kind, START_KINDS)
        _choice("kernel.type", self.kernel.type, KERNEL_TYPES)
        _choice("flat.damping_mode", self.flat.damping_mode, ("riemannian", "euclidean"))
        _choice("rollout.method", self.rollout.method, ("euler", "semi_implicit", "rk4"))
        positive = {
            "obstacle.radius": self.obstacle.radius,
            "obstacle.size": self.obstacle.size,
            "kernel.radius_scale": self.kernel.radius_scale,
            "kernel.support_scale": self.kernel.support_scale,
            "rollout.dt": self.rollout.dt,
            "rollout.duration": self.rollout.duration,
            "metrics.tolerance": self.metrics.tolerance,
            "flat.stiffness": self.flat.stiffness,
            "bump.radius": self.bump.radius,
            "plots.resolution": self.plots.resolution,
        }
        for key, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{key} must be positive, got {value}")
        if not 0.0 < self.kernel.epsilon < 1.0:
            raise ConfigError(f"kernel.epsilon is the kernel value at the radius and must lie in (0, 1), got {self.kernel.epsilon}")
        if self.flat.damping is not None and not self.flat.damping > 0:
            raise ConfigError(f"flat.damping must be positive or null (critical damping), got {self.flat.damping}")
        if len(self.flat.attractor) != self.flat.dim:
            raise ConfigError(f"flat.attractor has {len(self.flat.attractor)} values for flat.dim = {self.flat.dim}")
        if self.starts.count < 0:
            raise ConfigError(f"starts.count must be ≥ 0, got {self.starts.count}")
        if self.obstacle.points < 1:
            raise ConfigError(f"obstacle.points must be ≥ 1, got {self.obstacle.points}")
        if isinstance(self.obstacle.facing, str) and self.obstacle.facing != "attractor":
            raise ConfigError(f"obstacle.facing must be 'attractor' or an angle in degrees, got {self.obstacle.facing!r}")
        if self.motion == "geodesic" and self.starts.speed <= 0:
            raise ConfigError("motion=geodesic does not move from rest: set starts.speed > 0")
        if self.dissipation.directional > 0 and not self.dissipation.reference:
            raise ConfigError("dissipation.directional > 0 needs dissipation.reference: a first-order run directory")
        _choice("dissipation.norm", self.dissipation.norm, ("euclidean", "metric"))
        if self.dissipation.in_metric and self.dissipation.norm == "metric":
            raise ConfigError("dissipation.in_metric=true with dissipation.norm=metric has no sign in the energy; "
                              "set one of them")
        if self.dissipation.speed_scale is not None and not self.dissipation.speed_scale > 0:
            raise ConfigError(f"dissipation.speed_scale must be positive (a speed in the data's units per second), "
                              f"got {self.dissipation.speed_scale}; or null for the printed unit vector")
        from geods_cli.dynamics.modifiers import check_gate  # (the term's own rules)

        try:
            check_gate(self.dissipation.gate_at_rest, self.dissipation.speed_scale, self.dissipation.gate_mode)
        except ValueError as err:
            raise ConfigError(f"dissipation.{err}") from None
        if self.bump.neighbours < 1:
            raise ConfigError(f"bump.neighbours must be ≥ 1, got {self.bump.neighbours}")


def _choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{key}={value!r} is not one of {', '.join(allowed)}")


# --------------------------------------------------------------------------------------------
# dict → dataclass with validation
# --------------------------------------------------------------------------------------------

_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin in (list, tuple):
        return "a list"
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert lists to tuples where declared."""
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        errors = []
        for arg in typing.get_args(tp):
            try:
                return _convert(value, arg, key)
            except ConfigError as err:
                errors.append(err)
        raise ConfigError(f"{key} must be {_type_name(tp)}, got {value!r}")
    if tp is type(None):
        if value is None:
            return None
        raise ConfigError(f"{key} must be null, got {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key} must be a mapping, got {value!r}")
        return _build(tp, value, key + ".")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        (item,) = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return tuple(_convert(v, item, f"{key}[{i}]") for i, v in enumerate(value))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        (item,) = typing.get_args(tp)
        return [_convert(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{key} must be a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key} must be a string, got {value!r}")
    raise ConfigError(f"{key}: unsupported setting type {tp!r}")  # pragma: no cover


def _build(cls: type, data: dict, prefix: str = "") -> Any:
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise ConfigError(
            f"unknown setting {prefix}{unknown[0]}; the keys of {prefix.rstrip('.') or 'the obstacles config'} are "
            f"{', '.join(names)}"
        )
    kwargs = {k: _convert(v, hints[k], prefix + k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except TypeError as err:  # pragma: no cover - every field has a default
        raise ConfigError(f"{prefix.rstrip('.') or 'obstacles'}: {err}") from None


def settings_from_dict(d: dict) -> ObstacleSettings:
    """Validate a plain (Hydra-resolved) dict and build :class:`ObstacleSettings`.

    Missing keys take their defaults. ``defaults`` and ``hydra`` (which Hydra may leave in a
    composed config) and the command-level keys ``run_dir``, ``suite``, ``arm2_run`` of
    ``conf/obstacles.yaml`` (handled by :mod:`geods_cli.obstacles.task`) are ignored.

    Raises
    ------
    ConfigError
        One line naming the first unknown key or ill-typed value.
    """
    if not isinstance(d, dict):
        raise ConfigError(f"the obstacles config must be a mapping, got {type(d).__name__}")
    data = {k: v for k, v in d.items() if k not in IGNORED_KEYS}
    return _build(ObstacleSettings, data)


def settings_to_dict(s: ObstacleSettings) -> dict:
    """Plain-dict form (tuples as lists), the inverse of :func:`settings_from_dict`."""

    def plain(v):
        if isinstance(v, (tuple, list)):
            return [plain(u) for u in v]
        if isinstance(v, dict):
            return {k: plain(u) for k, u in v.items()}
        return v

    return plain(dataclasses.asdict(s))
