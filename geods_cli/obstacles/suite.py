"""The scenario suite: the paper's obstacle claims, each turned into measured numbers.

:data:`SUITE` maps a scenario name to its claim (what the paper's figures show) and to the
command-line overrides that set it up: the same motion and obstacle presets a user types
(``conf/motion/``, ``conf/obstacle/``: each carries the settings under which its claim holds),
composed by Hydra from ``conf/obstacles.yaml`` (:func:`suite_settings`), plus the few keys a row
varies. :func:`run_all_scenarios` runs them (each into its own sub-directory, with
:func:`~geods_cli.obstacles.runner.run_obstacles`) and writes one table as Markdown, CSV and
LaTeX. The learned two-link-arm rows need a trained run (``arm2_run``); without it they are
skipped and listed as such.

Flat-space geometry: attractor at the origin, K = I and the authors' Euclidean damping. Ball rows
(``obstacle=ball``): a ball of radius 0.1 at (−0.5, 0), Gaussian kernel of weight 2 and value 0.5
at the radius, D = 2I (critical), 20 s at dt = 0.01 (semi-implicit Euler). Concave rows
(``obstacle=semicircle|horseshoe``): 50 discs of radius 0.05 on an arc of radius 0.2 about
(−0.6, 0) whose cavity opens away from the attractor (±90°, ±135°), kernels of weight 4 and value
ε = 0.85 at each disc radius, D = I, 60 s / 120 s, for the first-order, harmonic and hybrid rows
alike. All rows: 32 seeded starts at rest on an arc (±30°) behind the obstacle, 0.5 from its
centre — every straight path to x* is blocked. Hybrid rows (``motion=hybrid``): τ_S = 1000,
ℓ = 0.005 (0.02 for the horseshoe), approach cone cos θ_S = 0.5 (see
:class:`~geods_cli.dynamics.modifiers.HybridDS`), integrated with RK4: the flanks of the ridge are
steep, and there the semi-implicit Euler step of 0.01 s is not converged — it can let a start
through that the converged flow stalls or drives into the wall, and the reverse.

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

__all__ = ["SUITE", "SuiteEntry", "changed", "preset", "run_all_scenarios", "suite_settings", "TABLE_COLUMNS"]


@dataclass(frozen=True)
class SuiteEntry:
    """One row of the suite: the paper's claim and the command-line overrides that set it up."""

    claim: str
    overrides: tuple[str, ...] = ()
    needs_run: bool = False


def _merge(base: dict, over: dict) -> dict:
    """``over`` merged into a deep copy of ``base`` (nested dicts merged key by key)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def changed(config: dict, reference: dict) -> dict:
    """The keys of ``config`` (nested) whose values differ from ``reference``'s: what a user set."""
    out = {}
    for k, v in config.items():
        r = reference.get(k)
        if isinstance(v, dict) and isinstance(r, dict):
            sub = changed(v, r)
            if sub:
                out[k] = sub
        elif v != r:
            out[k] = copy.deepcopy(v)
    return out


_SEMI, _SHOE, _ARM = ("obstacle=semicircle",), ("obstacle=horseshoe",), ("obstacle=arm2_demo",)

SUITE: dict[str, SuiteEntry] = {
    "ball_first": SuiteEntry("first order, direct: avoids a convex obstacle, reaches x*", ("motion=first",)),
    "ball_second_static": SuiteEntry(
        "second order, static deformation: stagnates right after the obstacle", ("motion=second_static",)),
    "ball_second_velocity": SuiteEntry(
        "second order, velocity-dependent deformation: avoids it and reaches x*", ("motion=second_velocity",)),
    "ball_second_static_riemannian": SuiteEntry(
        "as second_static with the paper's Theorem-1 damping G⁻¹Dẋ (not in the paper's figures)",
        ("motion=second_static", "flat.damping_mode=riemannian")),
    "ball_second_velocity_riemannian": SuiteEntry(
        "as second_velocity with the paper's Theorem-1 damping G⁻¹Dẋ (not in the paper's figures)",
        ("motion=second_velocity", "flat.damping_mode=riemannian")),
    "ball_geodesic": SuiteEntry(
        "geodesic (speed 0.3 toward x*): deflected, or captured when passing close to the source", ("motion=geodesic",)),
    "semicircle_first": SuiteEntry("concave, first order: stagnates at the cavity", (*_SEMI, "motion=first")),
    "semicircle_harmonic": SuiteEntry("concave, harmonic (velocity-dependent): stagnates at the cavity",
                                      (*_SEMI, "motion=second_velocity")),
    "semicircle_hybrid": SuiteEntry("concave, hybrid geodesic/harmonic: slides off the obstacle, reaches x*",
                                    (*_SEMI, "motion=hybrid")),
    "horseshoe_first": SuiteEntry("concave, first order: stagnates at the cavity", (*_SHOE, "motion=first")),
    "horseshoe_harmonic": SuiteEntry("concave, harmonic (velocity-dependent): stagnates at the cavity",
                                     (*_SHOE, "motion=second_velocity")),
    "horseshoe_hybrid": SuiteEntry("concave, hybrid geodesic/harmonic: slides off the obstacle, reaches x*",
                                   (*_SHOE, "motion=hybrid")),
    "arm2_direct": SuiteEntry(
        "learned field, ball on a test demonstration, direct deformation: avoids it (the 3 test starts)",
        (*_ARM, "method=direct"), needs_run=True),
    "arm2_classical": SuiteEntry(
        "learned field, same ball, classical ambient metric (baseline; the 3 test starts)",
        (*_ARM, "method=classical"), needs_run=True),
    "arm2_direct_32": SuiteEntry(
        "as arm2_direct from 32 starts: the test starts and seeded copies jittered by N(0, 0.03²)",
        (*_ARM, "method=direct", "starts.count=32"), needs_run=True),
    "arm2_classical_32": SuiteEntry("as arm2_classical from the same 32 starts",
                                    (*_ARM, "method=classical", "starts.count=32"), needs_run=True),
}

TABLE_COLUMNS = ("n_starts", "reached", "penetrated", "min_clearance", "stagnated", "path_ratio", "t_reach_median",
                 "t_reach_max", "axis_n_starts", "axis_reached", "axis_penetrated")


def preset(overrides=()) -> dict:
    """The scenario keys of ``conf/obstacles.yaml`` composed with command-line ``overrides`` (the
    presets included), as a plain dict without the command-level keys."""
    from omegaconf import OmegaConf

    from geods_cli.compose import compose
    from geods_cli.obstacles.settings import COMMAND_KEYS

    d = OmegaConf.to_container(compose("obstacles", list(overrides)), resolve=True)
    return {k: v for k, v in d.items() if k not in COMMAND_KEYS}


def suite_settings(name: str, base: dict | None = None, arm2_run: str | Path | None = None,
                   motion: str | None = None) -> ObstacleSettings:
    """Settings of suite entry ``name``: its presets ← ``base`` (what a user changed, e.g. shorter
    horizons) ← the learned field and its motion for the rows that need a run."""
    entry = SUITE[name]
    d = _merge(preset(entry.overrides), base or {})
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
        Keys applied over every entry's presets (e.g. ``{"plots": {"enabled": False}}``).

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
