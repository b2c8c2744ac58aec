"""Run one obstacle scenario: build the field and its modifiers, roll out, measure, write artefacts.

:func:`run_obstacles` is the work behind ``geods obstacles``: :mod:`geods_cli.obstacles.task` validates the
composed config, creates the run directory (config, provenance, log) with :mod:`geods_cli.runs`,
calls it and writes ``metrics.json`` from the returned flat dict. This module writes only the
scenario's own artefacts into ``run_dir``:

* ``starts.csv``       one row per start (initial state, per-start metrics);
* ``summary.md``       the scenario's numbers as a Markdown table, headed by a warning line when any
  rollout entered an obstacle (the same line goes to stderr);
* ``rollouts.npz``     t (S,), x (S, B, d) with and without the obstacle (every 5th record);
* ``figures/*.png|pdf`` field with obstacles and rollouts, det G with metric ellipses, the
  deformed embedded surface, metric and Christoffel ellipses along a streamline (2-D only).
"""

from __future__ import annotations

import copy
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams
from geods_cli.dynamics.integrate import rollout
from geods_cli.dynamics.modifiers import (
    ExponentialDissipation,
    bump,
    deform,
    hybrid,
    obstacle_embedding,
)
from geods_cli.dynamics.spd import SPDMatrix
from geods_cli.dynamics.systems import DynamicalSystem, FirstOrderDS, GeodesicDS, SecondOrderDS
from geods_cli.errors import ConfigError, RunError
from geods_cli.geometry.embedding import FlatEmbedding
from geods_cli.geometry.kernels import ChartKernels, VelocityGatedKernels
from geods_cli.obstacles.metrics import PerStart, per_start_metrics, summarise
from geods_cli.obstacles.scenarios import (
    Obstacle,
    Starts,
    build_kernels,
    build_obstacle,
    build_starts,
    point_on_trajectory,
)
from geods_cli.obstacles.settings import ObstacleSettings

__all__ = ["Field", "Scenario", "build_scenario", "load_field", "run_obstacles", "simulate"]

DTYPE = torch.float64
RECORD_STRIDE = 5  # rollouts.npz keeps every 5th state


@dataclass
class Field:
    """The base field and what a trained run adds (test starts, test paths, training points)."""

    system: DynamicalSystem
    test_starts: np.ndarray | None = None
    test_paths: list[np.ndarray] | None = None
    train_points: np.ndarray | None = None
    source: str = "flat"
    reference: DynamicalSystem | None = None  # a second-order run's first-order model (its deployed form's)
    train_data: object = None                 # the run's training demonstrations (a Dataset: the data scales)


@dataclass
class Scenario:
    """Everything a scenario rolls out: modified and obstacle-free systems, obstacle, starts."""

    settings: ObstacleSettings
    field: Field
    system: DynamicalSystem
    free: DynamicalSystem
    obstacle: Obstacle
    kernels: ChartKernels
    starts: Starts
    included: np.ndarray
    deployed: str = "none"  # the deployed form the trained field runs in, or "none"


# --------------------------------------------------------------------------------------------
# Fields
# --------------------------------------------------------------------------------------------


def _flat_field(s: ObstacleSettings) -> Field:
    f = s.flat
    k = SPDMatrix(f.dim, "spherical", torch.tensor(f.stiffness, dtype=DTYPE), learnable=False)
    att = torch.tensor(f.attractor, dtype=DTYPE)
    if s.motion == "first":
        return Field(FirstOrderDS(FlatEmbedding(f.dim), k, att).to(DTYPE))
    damping = 2.0 * math.sqrt(f.stiffness) if f.damping is None else f.damping
    dmp = SPDMatrix(f.dim, "spherical", torch.tensor(damping, dtype=DTYPE), learnable=False)
    return Field(SecondOrderDS(FlatEmbedding(f.dim), k, dmp, att, damping_mode=f.damping_mode).to(DTYPE))


def _trajectories(dataset) -> list[np.ndarray]:
    return [np.asarray(t.x, dtype=np.float64) for t in dataset.trajectories]


def _field_from_run(run, source: str, reference_run: str | None = None) -> Field:
    model = copy.deepcopy(run.model).to(DTYPE).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    test = _trajectories(run.test) if run.test is not None else None
    train = np.concatenate(_trajectories(run.train)) if run.train is not None else None
    starts = np.stack([p[0] for p in test]) if test else None
    reference = None
    if model.order == 2:
        from geods_cli.deployment import first_order_reference

        try:
            found = first_order_reference(run, reference_run)
        except (ConfigError, RunError) as err:  # its init_from run is gone: the plain system, said once
            print(f"geods obstacles: warning: no deployed form for {source} ({err})", file=sys.stderr)
            found = None
        if found is not None:
            reference = copy.deepcopy(found.model).to(DTYPE).eval()
    return Field(model, starts, test, train, source, reference, run.train)


def load_field(s: ObstacleSettings, field_system=None) -> Field:
    """The base field: ``field_system`` if given (a DynamicalSystem or a loaded run), ``flat``,
    or the trained run at ``s.field`` (via :func:`geods_cli.runs.load_run`)."""
    if field_system is not None:
        if isinstance(field_system, DynamicalSystem):
            system = copy.deepcopy(field_system).to(DTYPE).eval()
            return Field(system, source="given")
        return _field_from_run(field_system, "given run", s.deploy.reference)
    if s.field == "flat":
        return _flat_field(s)
    try:
        from geods_cli.runs import load_run
    except ImportError as err:  # pragma: no cover - until the run layer exists
        raise RunError(f"field={s.field}: loading trained runs needs geods_cli.runs ({err})") from None
    path = Path(s.field)
    if not path.exists():
        raise RunError(f"field={s.field} is neither 'flat' nor an existing run directory")
    return _field_from_run(load_run(path), str(path), s.deploy.reference)


# --------------------------------------------------------------------------------------------
# Scenario assembly
# --------------------------------------------------------------------------------------------


def _check_motion(base: DynamicalSystem, motion: str) -> None:
    if motion == "first" and base.order != 1:
        raise ConfigError(f"motion=first needs a first-order field; this field is of order {base.order}")
    if motion != "first" and not isinstance(base, SecondOrderDS):
        raise ConfigError(f"motion={motion} needs a second-order field (SecondOrderDS); got {type(base).__name__}")


def _reference(path: str) -> DynamicalSystem:
    from geods_cli.runs import load_run

    ref = copy.deepcopy(load_run(Path(path)).model).to(DTYPE).eval()
    if ref.order != 1:
        raise ConfigError(f"dissipation.reference={path} is not a first-order run")
    return ref


def _with_dissipation(system: DynamicalSystem, s: ObstacleSettings, reference: DynamicalSystem | None) -> DynamicalSystem:
    d = s.dissipation
    if system.order != 2:
        if d.directional > 0 or d.exponential > 0:
            raise ConfigError("dissipation terms apply to second-order motions only")
        return system
    if d.directional > 0:
        try:
            system = DirectionalDissipation(system, reference, DirectionalParams(
                d.directional, in_metric=d.in_metric, norm=d.norm, speed_scale=d.speed_scale,
                gate_at_rest=d.gate_at_rest, gate_mode=d.gate_mode))
        except ValueError as err:
            raise ConfigError(f"dissipation: {err}") from None
    if d.exponential > 0:
        system = ExponentialDissipation(system, d.exponential, d.exponential_tau)
    return system


#: The motions a trained field runs in its deployed form (:func:`_deployed`).
DEPLOYED_MOTIONS = ("first", "second_static", "second_velocity", "hybrid")


def _deployed(system, free, field: Field, kernels, s: ObstacleSettings):
    """The scenario's system and its obstacle-free twin in their deployed form
    (:func:`geods_cli.deployment.deploy_field` under ``s.deploy``), and the form in words ("none"
    when they run as built). Only a trained field is deployed, with no explicit dissipation or
    bump. A first order gets its speed floor; a second order (static, velocity-gated or hybrid)
    with a first-order model is steered toward that model deformed by the same static kernels, so
    that it avoids the obstacle too, and its twin toward the undeformed model. The geodesic motion
    has none: it is the free geodesic flow of the deformed manifold, with no potential and no
    first-order model to steer toward."""
    from geods_cli.deployment import deploy_field

    if (s.deploy.form == "none" or field.source == "flat" or s.motion not in DEPLOYED_MOTIONS
            or s.dissipation.directional > 0 or s.bump.enabled):
        return system, free, "none"
    if s.motion == "first":
        out, twin = deploy_field(system, s.deploy), deploy_field(free, s.deploy)
    else:
        if field.reference is None:
            return system, free, "none"
        out = deploy_field(system, s.deploy, field.train_data, deform(field.reference, kernels, s.method), source="its "
                           "first-order model")
        twin = deploy_field(free, s.deploy, field.train_data, field.reference)
    return out.system, twin.system, (out.form if out.deployed else "none")


def build_scenario(s: ObstacleSettings, field_system=None) -> Scenario:
    """Assemble the field, its modifiers, the obstacle, its kernels and the starts."""
    torch.manual_seed(s.seed)
    field = load_field(s, field_system)
    base = field.system
    _check_motion(base, s.motion)
    if s.bump.enabled:
        if field.train_points is None:
            raise ConfigError("bump.enabled needs a trained field whose run provides training data")
        pts = field.train_points
        if len(pts) > s.bump.max_points:
            pts = pts[np.linspace(0, len(pts) - 1, s.bump.max_points).astype(int)]
        base = bump(base, torch.as_tensor(pts, dtype=DTYPE), s.bump.radius, s.bump.neighbours)
    attractor = base.attractor.detach().cpu().numpy()
    center = None
    if s.obstacle.on_demo is not None:
        if not field.test_paths:
            raise ConfigError("obstacle.on_demo needs a trained field with test demonstrations")
        if len(s.obstacle.on_demo) != 2:
            raise ConfigError("obstacle.on_demo must be [index, fraction]")
        index, frac = int(s.obstacle.on_demo[0]), float(s.obstacle.on_demo[1])
        if not 0 <= index < len(field.test_paths):
            raise ConfigError(f"obstacle.on_demo index {index} is out of range (0..{len(field.test_paths) - 1})")
        center = point_on_trajectory(field.test_paths[index], frac)
    obstacle = build_obstacle(s.obstacle, base.dim, attractor, center)
    embedding = base.embedding
    kernels = build_kernels(obstacle, s.kernel, n_out=embedding.n_out if s.method == "direct" else 1)
    gated = VelocityGatedKernels(kernels, s.gate.tau, s.gate.cos_ref)
    reference = _reference(s.dissipation.reference) if s.dissipation.directional > 0 else None
    free: DynamicalSystem = base
    if s.motion in ("first", "second_static"):
        system = deform(base, kernels, s.method)
    elif s.motion == "second_velocity":
        system = deform(base, gated, s.method)
    elif s.motion == "geodesic":
        deformed, _ = obstacle_embedding(embedding, kernels, s.method)
        system, free = GeodesicDS(deformed, base.attractor), GeodesicDS(embedding, base.attractor)
    else:
        system = hybrid(base, gated, s.method, s.hybrid.tau, s.hybrid.level, s.hybrid.cos_ref)
    system = _with_dissipation(system, s, reference)
    free = _with_dissipation(free, s, reference)
    system, free, deployed = _deployed(system, free, field, kernels, s)
    starts = build_starts(s.starts, obstacle, attractor, s.seed, field.test_starts)
    if s.motion == "first" and s.starts.kind == "ring":
        included = starts.axis_angle.numpy() >= s.starts.exclude_angle
    else:
        included = np.ones(len(starts.x0), dtype=bool)
    return Scenario(s, field, system, free, obstacle, kernels, starts, included, deployed)


# --------------------------------------------------------------------------------------------
# Rollouts and outputs
# --------------------------------------------------------------------------------------------


def simulate(system: DynamicalSystem, starts: Starts, s: ObstacleSettings):
    """Roll ``system`` out from the starts over the scenario's horizon (every state recorded)."""
    steps = int(round(s.rollout.duration / s.rollout.dt))
    v0 = starts.v0.to(DTYPE) if system.order == 2 else None
    return rollout(system, starts.x0.to(DTYPE), v0, dt=s.rollout.dt, steps=steps, method=s.rollout.method)


def _write_starts_csv(path: Path, sc: Scenario, m: PerStart, free_len: np.ndarray) -> None:
    d = sc.starts.x0.shape[1]
    head = ["start"] + [f"x0_{i + 1}" for i in range(d)] + [f"v0_{i + 1}" for i in range(d)]
    head += ["axis_angle_deg", "included", "reached", "t_reach", "penetrated", "min_clearance", "stagnated",
             "stagnation_time", "path_length", "free_path_length", "path_ratio", "final_distance"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for b in range(len(sc.starts.x0)):
            row = [b] + [repr(float(u)) for u in sc.starts.x0[b]] + [repr(float(u)) for u in sc.starts.v0[b]]
            row += [f"{float(sc.starts.axis_angle[b]):.6g}", int(sc.included[b]), int(m.reached[b]),
                    f"{m.t_reach[b]:.6g}", int(m.penetrated[b]), f"{m.min_clearance[b]:.6g}", int(m.stagnated[b]),
                    f"{m.stagnation_time[b]:.6g}", f"{m.path_length[b]:.6g}", f"{free_len[b]:.6g}",
                    f"{m.path_length[b] / max(free_len[b], 1e-300):.6g}", f"{m.final_distance[b]:.6g}"]
            w.writerow(row)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.4g}"
    return str(v)


def entered_warning(name: str, metrics: dict) -> str:
    """One line when any rollout of the scenario entered an obstacle (``penetrated`` > 0), else ""."""
    share, n = float(metrics.get("penetrated") or 0.0), int(metrics.get("n_starts") or 0)
    if not share > 0:
        return ""
    return (f"{round(share * n)} of {n} rollouts ({100 * share:.0f} %) enter the obstacle in scenario '{name}' "
            "(min_clearance < 0; see summary.md)")


def _write_summary(path: Path, s: ObstacleSettings, metrics: dict, field: Field, warning: str = "",
                   deployed: str = "none") -> None:
    lines = [f"# Obstacle scenario `{s.name}`", "",
             f"field `{field.source}`, obstacle `{s.obstacle.shape}`, method `{s.method}`, motion `{s.motion}`, "
             f"kernel `{s.kernel.type}` (η = {s.kernel.weight}, ε = {s.kernel.epsilon}), "
             f"{metrics['n_starts']} starts ({s.starts.kind}), {s.rollout.duration} s at dt = {s.rollout.dt}"
             + (f", deployed with {deployed}" if deployed != "none" else ""), "",
             "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in metrics.items()]
    if warning:
        lines[2:2] = [f"**Warning:** {warning}.", ""]
    path.write_text("\n".join(lines) + "\n")


def run_obstacles(settings: ObstacleSettings, run_dir: Path, field_system=None) -> dict:
    """Run one scenario and write its artefacts into ``run_dir`` (which must exist).

    Parameters
    ----------
    settings : ObstacleSettings
    run_dir : Path
        The run directory created by the caller; ``starts.csv``, ``summary.md``,
        ``rollouts.npz`` and ``figures/`` are written into it.
    field_system : DynamicalSystem or loaded run, optional
        Overrides ``settings.field`` (tests and Python callers).

    Returns
    -------
    dict
        Flat metrics: ``reached``, ``penetrated``, ``min_clearance``, ``stagnated``,
        ``path_ratio``, ``n_starts`` and the extra keys of :func:`~geods_cli.obstacles.metrics.summarise`.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    sc = build_scenario(settings, field_system)
    ro = simulate(sc.system, sc.starts, settings)
    ro_free = simulate(sc.free, sc.starts, settings)
    if not torch.isfinite(ro.x).all():
        raise RunError(f"scenario {settings.name}: the rollout diverged (non-finite states); lower rollout.dt")
    attractor = sc.field.system.attractor.to(DTYPE)
    m = per_start_metrics(ro.x, ro.v, settings.rollout.dt, attractor, sc.obstacle, settings.metrics)
    free_len = (ro_free.x[1:] - ro_free.x[:-1]).norm(dim=-1).sum(0).numpy()
    metrics = summarise(m, free_len, sc.included)
    _write_starts_csv(run_dir / "starts.csv", sc, m, free_len)
    warning = entered_warning(settings.name, metrics)
    if warning:
        print(f"geods obstacles: warning: {warning}", file=sys.stderr, flush=True)
    _write_summary(run_dir / "summary.md", settings, metrics, sc.field, warning, sc.deployed)
    np.savez_compressed(run_dir / "rollouts.npz", t=ro.t[::RECORD_STRIDE].numpy(), x=ro.x[::RECORD_STRIDE].numpy(),
                        x_free=ro_free.x[::RECORD_STRIDE].numpy(), included=sc.included)
    if settings.plots.enabled and sc.system.dim == 2:
        from geods_cli.obstacles.plots import scenario_figures

        scenario_figures(sc, ro, ro_free, run_dir / "figures")
    return metrics
