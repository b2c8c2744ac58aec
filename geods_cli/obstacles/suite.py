"""The scenario suite: the paper's obstacle claims, each turned into measured numbers.

:data:`SUITE` maps a scenario name to its claim (what the paper's figures show) and to the
overrides it applies on top of the defaults of :class:`~geods_cli.obstacles.settings.ObstacleSettings`.
:func:`run_all_scenarios` runs them (each into its own sub-directory, with
:func:`~geods_cli.obstacles.runner.run_obstacles`) and writes one table as Markdown, CSV and
LaTeX. The learned two-link-arm rows need a trained run (``arm2_run``); without it they are
skipped and listed as such. Learned-field rows: a ball of radius 0.1 rad at half the arc length
of the first test demonstration, kernel weight 3, 90 s horizon, tolerance 0.05 rad.

Flat-space geometry: attractor at the origin, K = I and the authors' Euclidean damping. Ball rows:
a ball of radius 0.1 at (−0.5, 0), Gaussian kernel of weight 2 and value 0.5 at the radius,
D = 2I (critical), 20 s at dt = 0.01 (semi-implicit Euler). Concave rows: 50 discs of radius 0.05
on an arc of radius 0.2 about (−0.6, 0) whose cavity opens away from the attractor (semicircle
±90°, horseshoe ±135°), kernels of weight 4 and value ε = 0.85 at each disc radius (σ ≈ 1.24 r:
the steepest part of each kernel lies *outside* the disc), D = I (under-damped, so the motion
keeps the speed the geodesic phase lives on); the same kernels, D and horizon
(:data:`CONCAVE_HORIZON`: 60 s semicircle, 120 s horseshoe) for the first-order, harmonic and
hybrid rows. All rows: 32 seeded starts at rest on an arc (±30°) behind the obstacle, 0.5 from its
centre — every straight path to x* is blocked. Hybrid switch: τ_S = 1000, ℓ = 0.005 (0.02 for the
horseshoe), approach cone cos θ_S = 0.5 (see :class:`~geods_cli.dynamics.modifiers.HybridDS`),
integrated with RK4.

Why the hybrid rows integrate with RK4: the flanks of the ridge are steep, and there the
semi-implicit Euler step of 0.01 s is not converged for the concave scenes — it can let a start
through that the converged flow stalls or drives into the wall, and the reverse; RK4 at 0.01 s is
converged there.

How the concave rows behave: the 50 overlapping kernels add up to a ridge along the arc and a dome
over the cavity, tens of units high. The harmonic and first-order fields stall in front of it (the
metric G = I + ∇ψ̄∇ψ̄ᵀ kills the pull toward x* where the slope faces it). The hybrid's geodesic
phase keeps ½ẋᵀGẋ, so on the steep slope it moves slowly in the chart while it climbs; the flows
gather on the mirror axis at the mouth of the cavity — a saddle of the hybrid field — and slide off
it sideways, then the harmonic part takes them around the outside of the obstacle to x*. The time
to slide off grows like log(1/offset) with the start's offset from the axis, hence the long
horizons. A start exactly on the axis stays on it by the mirror symmetry of the scene (any
symmetric, continuous field), so it never reaches x*, and starts very near the axis may not reach
it within the horizon. Weight 4 makes the ridge high enough that a near-axis start slides off it
rather than climbing over. The measured outcomes: docs/results/obstacles.md.
"""

from __future__ import annotations

import copy
import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from geods_cli.obstacles.runner import run_obstacles
from geods_cli.report import markdown_table
from geods_cli.obstacles.settings import ObstacleSettings, settings_from_dict, settings_to_dict

__all__ = ["SUITE", "SuiteEntry", "run_all_scenarios", "suite_settings", "TABLE_COLUMNS"]


@dataclass(frozen=True)
class SuiteEntry:
    """One row of the suite: the paper's claim and the overrides that set the scenario up."""

    claim: str
    overrides: dict = field(default_factory=dict)
    needs_run: bool = False


def _merge(base: dict, over: dict) -> dict:
    """``over`` merged into a deep copy of ``base`` (nested dicts merged key by key)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


CONCAVE_HORIZON = {"semicircle": 60.0, "horseshoe": 120.0}
"""Seconds of the concave rows (first, harmonic and hybrid alike): the hybrid's escape is slow."""


def _concave(shape: str) -> dict:
    return {
        "obstacle": {"shape": shape, "center": [-0.6, 0.0], "size": 0.2, "radius": 0.05, "points": 50,
                     "span": 90.0 if shape == "semicircle" else 135.0},
        "kernel": {"weight": 4.0, "epsilon": 0.85},
        "flat": {"damping": 1.0},
        "rollout": {"duration": CONCAVE_HORIZON[shape]},
    }


def _hybrid(shape: str, level: float = 0.005) -> dict:
    """A concave row with the hybrid switch, integrated with RK4 (see the module notes)."""
    return _merge(_concave(shape), {"motion": "hybrid", "hybrid": {"tau": 1000.0, "level": level, "cos_ref": 0.5},
                                    "rollout": {"method": "rk4"}})


def _arm2(method: str, count: int) -> dict:
    """A ball of radius 0.1 rad at half the arc length of test demonstration 0 (joint space).

    The learned field is slower than the flat one (demonstrations last 20 s) and the detour
    slows it further, hence a 90 s horizon, a 0.05 rad tolerance and a 0.002 rad/s stagnation
    speed. Kernel weight 3: where the learned slope ∇ψ opposes the kernel's, ψ̂ = ψ + ηk is flat
    and the obstacle invisible, so too low a weight lets a trained field into the ball, and too
    high a one stalls the flow in front of it; 3 lies between (docs/results/obstacles.md).
    """
    return {
        "method": method,
        "obstacle": {"shape": "ball", "radius": 0.1, "on_demo": [0, 0.5]},
        "kernel": {"weight": 3.0},
        "starts": {"kind": "demos", "count": count, "jitter": 0.03},
        "rollout": {"duration": 90.0},
        "metrics": {"tolerance": 0.05, "stagnation_speed": 0.002},
    }

SUITE: dict[str, SuiteEntry] = {
    "ball_first": SuiteEntry("first order, direct: avoids a convex obstacle, reaches x*", {"motion": "first"}),
    "ball_second_static": SuiteEntry(
        "second order, static deformation: stagnates right after the obstacle", {"motion": "second_static"}),
    "ball_second_velocity": SuiteEntry(
        "second order, velocity-dependent deformation: avoids it and reaches x*", {"motion": "second_velocity"}),
    "ball_second_static_riemannian": SuiteEntry(
        "as second_static with the paper's Theorem-1 damping G⁻¹Dẋ (not in the paper's figures)",
        {"motion": "second_static", "flat": {"damping_mode": "riemannian"}}),
    "ball_second_velocity_riemannian": SuiteEntry(
        "as second_velocity with the paper's Theorem-1 damping G⁻¹Dẋ (not in the paper's figures)",
        {"motion": "second_velocity", "flat": {"damping_mode": "riemannian"}}),
    "ball_geodesic": SuiteEntry(
        "geodesic (speed 0.3 toward x*): deflected, or captured when passing close to the source",
        {"motion": "geodesic", "starts": {"speed": 0.3}}),
    "semicircle_first": SuiteEntry("concave, first order: stagnates at the cavity",
                                   {"motion": "first", **_concave("semicircle")}),
    "semicircle_harmonic": SuiteEntry("concave, harmonic (velocity-dependent): stagnates at the cavity",
                                      {"motion": "second_velocity", **_concave("semicircle")}),
    "semicircle_hybrid": SuiteEntry("concave, hybrid geodesic/harmonic: slides off the obstacle, reaches x*",
                                    _hybrid("semicircle")),
    "horseshoe_first": SuiteEntry("concave, first order: stagnates at the cavity",
                                  {"motion": "first", **_concave("horseshoe")}),
    "horseshoe_harmonic": SuiteEntry("concave, harmonic (velocity-dependent): stagnates at the cavity",
                                     {"motion": "second_velocity", **_concave("horseshoe")}),
    "horseshoe_hybrid": SuiteEntry(
        "concave, hybrid geodesic/harmonic: slides off the obstacle, reaches x*",
        _hybrid("horseshoe", 0.02)),
    "arm2_direct": SuiteEntry(
        "learned field, ball on a test demonstration, direct deformation: avoids it (the 3 test starts)",
        _arm2("direct", 0), needs_run=True),
    "arm2_classical": SuiteEntry(
        "learned field, same ball, classical ambient metric (baseline; the 3 test starts)",
        _arm2("classical", 0), needs_run=True),
    "arm2_direct_32": SuiteEntry(
        "as arm2_direct from 32 starts: the test starts and seeded copies jittered by N(0, 0.03²)",
        _arm2("direct", 32), needs_run=True),
    "arm2_classical_32": SuiteEntry("as arm2_classical from the same 32 starts", _arm2("classical", 32),
                                    needs_run=True),
}

TABLE_COLUMNS = ("n_starts", "reached", "penetrated", "min_clearance", "stagnated", "path_ratio", "t_reach_median",
                 "t_reach_max", "axis_n_starts", "axis_reached", "axis_penetrated")


def suite_settings(name: str, base: dict | None = None, arm2_run: str | Path | None = None,
                   motion: str | None = None) -> ObstacleSettings:
    """Settings of suite entry ``name``: defaults ← ``base`` (e.g. shorter horizons) ← the entry."""
    entry = SUITE[name]
    d = _merge(settings_to_dict(ObstacleSettings()), base or {})
    d = _merge(d, entry.overrides)
    d["name"] = name
    if entry.needs_run:
        if arm2_run is None:
            raise ValueError(f"suite entry {name} needs a trained run")
        d["field"] = str(arm2_run)
        if motion is not None:
            d["motion"] = motion
    return settings_from_dict(d)


def _fmt(v, latex: bool = False) -> str:
    if v is None or v == "":
        return "–"
    if isinstance(v, float):
        if math.isinf(v):
            return r"$\infty$" if latex else "inf"
        return f"{v:.3g}"
    return str(v)


def _write_tables(out: Path, rows: list[dict]) -> None:
    cols = ["scenario", "claim", *TABLE_COLUMNS]
    with (out / "scenarios.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([r.get(c, "") for c in cols])
    (out / "scenarios.md").write_text(markdown_table(cols, [[_fmt(r.get(c)) for c in cols] for r in rows]))
    short = ["scenario", "n_starts", "reached", "penetrated", "min_clearance", "stagnated", "path_ratio"]
    tex = [r"\begin{tabular}{l" + "r" * (len(short) - 1) + "}", r"\toprule",
           " & ".join(c.replace("_", r"\_") for c in short) + r" \\", r"\midrule"]
    tex += [" & ".join(_fmt(r.get(c), latex=True).replace("_", r"\_") for c in short) + r" \\" for r in rows]
    tex += [r"\bottomrule", r"\end{tabular}"]
    (out / "scenarios.tex").write_text("\n".join(tex) + "\n")


def run_all_scenarios(out_dir: Path, *, arm2_run: str | Path | None = None, names: list[str] | None = None,
                      base: dict | None = None) -> dict:
    """Run the suite into ``out_dir`` and write ``scenarios.{md,csv,tex}``.

    Parameters
    ----------
    out_dir : Path
        One sub-directory per scenario (its ``run_obstacles`` artefacts and ``metrics.json``).
    arm2_run : path, optional
        A trained ``arm2_demo1`` run for the learned-field rows (first or second order; the
        motion follows the model: ``first`` or ``second_velocity``).
    names : list of str, optional
        A subset of :data:`SUITE` (default: all).
    base : dict, optional
        Overrides applied under every entry (e.g. ``{"plots": {"enabled": False}}``).

    Returns
    -------
    dict
        Flat metrics ``<scenario>.<key>``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, flat = [], {}
    motion = None
    if arm2_run is not None:
        from geods_cli.runs import load_run

        motion = "first" if load_run(Path(arm2_run)).model.order == 1 else "second_velocity"
    for name in names or list(SUITE):
        entry = SUITE[name]
        if entry.needs_run and arm2_run is None:
            rows.append({"scenario": name, "claim": entry.claim + " (skipped: no trained run given)"})
            continue
        s = suite_settings(name, base, arm2_run, motion)
        sub = out / name
        metrics = run_obstacles(s, sub)
        (sub / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
        (sub / "settings.json").write_text(json.dumps(settings_to_dict(s), indent=1) + "\n")
        rows.append({"scenario": name, "claim": entry.claim, **metrics})
        flat.update({f"{name}.{k}": v for k, v in metrics.items()})
    _write_tables(out, rows)
    return flat
