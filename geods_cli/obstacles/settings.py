"""Typed settings of an obstacle scenario, and their validation from a plain dict.

The command line composes ``conf/obstacles.yaml`` with Hydra and hands the resolved plain dict to
:func:`settings_from_dict`, which validates it with :func:`geods_cli.config.typed` (the choices
and ranges are the field types below); below that boundary only these frozen dataclasses are
seen. Every unknown key, ill-typed or out-of-range value raises
:class:`~geods_cli.errors.ConfigError` with one line that names the key (dotted path), what was
given and what is expected.

Units: positions in the units of the field's chart (flat examples: the unit square of the
paper's figures; a trained field: its preprocessed data), times in seconds, angles in degrees.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from dataclasses import field as _field
from typing import Literal

from geods_cli.config import (
    Cosine,
    Degrees,
    DeploySpec,
    NonNegative,
    NonNegativeInt,
    OpenUnit,
    Positive,
    PositiveInt,
    typed,
)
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

COMMAND_KEYS = ("run_dir", "suite", "arm2_run", "docs_dir")  # geods obstacles' own keys, not scenario settings
IGNORED_KEYS = ("defaults", "hydra", *COMMAND_KEYS)
Motion = Literal["first", "second_static", "second_velocity", "geodesic", "hybrid"]
Shape = Literal["ball", "square", "semicircle", "horseshoe", "custom"]
StartKind = Literal["ring", "grid", "demos", "list"]
MOTIONS = typing.get_args(Motion)
SHAPES = typing.get_args(Shape)
START_KINDS = typing.get_args(StartKind)


@dataclass(frozen=True)
class FlatFieldSettings:
    """The hand-made base field ``field=flat``: a linear DS in flat space.

    ``stiffness``/``damping`` are spherical (s·I); ``damping=None`` gives the critically damped
    D = 2√K. ``damping_mode`` is ``euclidean`` (the authors' code since Dec 2023, which their
    obstacle figures use) or ``riemannian`` (the paper's Theorem 1).
    """

    dim: PositiveInt = 2
    stiffness: Positive = 1.0
    damping: Positive | None = None
    damping_mode: Literal["riemannian", "euclidean"] = "euclidean"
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

    shape: Shape = "ball"
    center: tuple[float, ...] = (-0.5, 0.0)
    radius: Positive = 0.1
    size: Positive = 0.2
    points: PositiveInt = 50
    span: Degrees | None = None
    facing: Literal["attractor"] | float = "attractor"
    centers: list[list[float]] | None = None
    radii: list[Positive] | None = None
    on_demo: list[float] | None = None


@dataclass(frozen=True)
class KernelSettings:
    """The deformation placed on each disc.

    ``gaussian``: σ = sqrt(−r_k²/(2 ln ε)) with r_k = ``radius_scale`` × disc radius;
    ``bump``: compact support of radius ``support_scale`` × disc radius. ``weight`` is η_i
    (the kernel height, in chart units), the same for every disc.
    """

    type: Literal["gaussian", "bump"] = "gaussian"
    weight: NonNegative = 2.0
    epsilon: OpenUnit = 0.5
    radius_scale: Positive = 1.0
    support_scale: Positive = 2.0


@dataclass(frozen=True)
class GateSettings:
    """Velocity gate s_i = S_τ(cos∠(ẋ, x̄_i − x) − cos θ_ref) (``second_velocity``, ``hybrid``)."""

    tau: Positive = 50.0
    cos_ref: Cosine = 0.0


@dataclass(frozen=True)
class HybridSettings:
    """Switch S = 1/(1 + exp(τ (ψ̄_S/η − level))) of the hybrid geodesic/harmonic field.

    ``cos_ref`` gives the switch its own approach cone (null: the deformation's gates); see
    :class:`~geods_cli.dynamics.modifiers.HybridDS`.
    """

    tau: Positive = 1000.0
    level: NonNegative = 0.005
    cos_ref: Cosine | None = 0.5


@dataclass(frozen=True)
class DissipationSettings:
    """Extra dissipation for second-order motions (0 disables a term).

    ``directional`` is λ_dir and needs ``reference``: the run directory of a trained first-order
    model of the same task (authors: λ 20, robot 15); ``in_metric`` puts it inside G⁻¹ (the
    authors' code; dissipative) instead of as printed, ``norm="metric"`` makes its unit vectors
    unit in G (dissipative too); ``speed_scale`` ε (data units per second) smooths the velocity's
    unit vector to ẋ/sqrt(|ẋ|² + ε²), so that no state is held at rest by the term's friction
    (:class:`~geods_cli.dynamics.deployed.DirectionalDissipation`); ``gate_at_rest`` (a multiple of
    ``speed_scale``, the gate's speed) removes at rest the push's uphill part along K(x − x*)
    (``gate_mode="push"``) or caps the base's pull against f₁ at half the push (``"pull"``), so that x* is the only
    equilibrium; ``exponential`` is λ_exp with
    ``exponential_tau`` τ (authors: 150 and 50).
    """

    directional: NonNegative = 0.0
    reference: str | None = None
    in_metric: bool = False
    norm: Literal["euclidean", "metric"] = "euclidean"
    speed_scale: Positive | None = None
    gate_at_rest: Positive | None = None
    gate_mode: Literal["push", "pull"] = "push"
    exponential: NonNegative = 0.0
    exponential_tau: Positive = 50.0


@dataclass(frozen=True)
class BumpSettings:
    """ψ_b = α(x)ψ: flatten a trained ψ beyond ``radius`` from its training positions."""

    enabled: bool = False
    radius: Positive = 0.5
    neighbours: PositiveInt = 1
    max_points: PositiveInt = 4000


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

    kind: StartKind = "ring"
    count: NonNegativeInt = 32
    radius: Positive = 0.5
    half_angle: Degrees = 30.0
    lower: tuple[float, ...] = (-1.0, -1.0)
    upper: tuple[float, ...] = (1.0, 1.0)
    points: list[list[float]] | None = None
    jitter: NonNegative = 0.0
    speed: NonNegative = 0.0
    exclude_angle: Degrees = 2.0


@dataclass(frozen=True)
class RolloutSettings:
    """Integration: ``duration`` seconds at step ``dt`` with ``method`` (see dynamics.integrate)."""

    dt: Positive = 0.01
    duration: Positive = 20.0
    method: Literal["euler", "semi_implicit", "rk4"] = "semi_implicit"


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds of the per-start metrics.

    reached: |x(T) − x*| < ``tolerance``; stagnated: the speed stays below ``stagnation_speed``
    for at least ``stagnation_time`` seconds in total while farther than ``stagnation_distance``
    from the attractor.
    """

    tolerance: Positive = 0.02
    stagnation_speed: NonNegative = 0.02
    stagnation_time: NonNegative = 1.0
    stagnation_distance: NonNegative = 0.05


@dataclass(frozen=True)
class PlotSettings:
    """Figures (2-D fields only): each in every format of ``formats``."""

    enabled: bool = True
    formats: tuple[str, ...] = ("png", "pdf")
    resolution: PositiveInt = 60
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
    seed: NonNegativeInt = 0
    field: str = "flat"
    motion: Motion = "first"
    method: Literal["direct", "classical"] = "direct"
    # a trained field runs in its deployed form (the deploy group; geods_cli.obstacles.runner._deployed): first
    # order with the speed floor, a second order with a first-order model (init_from, warm start or
    # deploy.reference) steered toward that model deformed by the same kernels; form none: as trained. The flat
    # field and the geodesic motion are unaffected.
    deploy: DeploySpec = _field(default_factory=DeploySpec)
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
        """The rules between fields (each field's own choices and range are its type)."""
        if len(self.flat.attractor) != self.flat.dim:
            raise ConfigError(f"flat.attractor has {len(self.flat.attractor)} values for flat.dim = {self.flat.dim}")
        if self.motion == "geodesic" and self.starts.speed <= 0:
            raise ConfigError("motion=geodesic does not move from rest: set starts.speed > 0")
        if self.dissipation.directional > 0 and not self.dissipation.reference:
            raise ConfigError("dissipation.directional > 0 needs dissipation.reference: a first-order run directory")
        if self.dissipation.in_metric and self.dissipation.norm == "metric":
            raise ConfigError("dissipation.in_metric=true with dissipation.norm=metric has no sign in the energy; "
                              "set one of them")
        from geods_cli.dynamics.deployed import check_gate  # (the term's own rules)

        try:
            check_gate(self.dissipation.gate_at_rest, self.dissipation.speed_scale, self.dissipation.gate_mode)
        except ValueError as err:
            raise ConfigError(f"dissipation.{err}") from None


def settings_from_dict(d: dict) -> ObstacleSettings:
    """Validate a plain (Hydra-resolved) dict and build :class:`ObstacleSettings`
    (:func:`geods_cli.config.typed`).

    Missing keys take their defaults. ``defaults`` and ``hydra`` (which Hydra may leave in a
    composed config) and the command-level keys :data:`COMMAND_KEYS` of
    ``conf/obstacles.yaml`` (handled by :mod:`geods_cli.obstacles.task`) are ignored.

    Raises
    ------
    ConfigError
        One line naming the first unknown key, ill-typed or out-of-range value.
    """
    if not isinstance(d, dict):
        raise ConfigError(f"the obstacles config must be a mapping, got {type(d).__name__}")
    return typed(ObstacleSettings, {k: v for k, v in d.items() if k not in IGNORED_KEYS})


def settings_to_dict(s: ObstacleSettings) -> dict:
    """Plain-dict form (tuples as lists), the inverse of :func:`settings_from_dict`."""

    def plain(v):
        if isinstance(v, (tuple, list)):
            return [plain(u) for u in v]
        if isinstance(v, dict):
            return {k: plain(u) for k, u in v.items()}
        return v

    return plain(dataclasses.asdict(s))
