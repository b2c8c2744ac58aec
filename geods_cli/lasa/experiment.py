"""The LASA handwriting benchmark (the field's standard; the paper does not report on it).

All 30 shapes (``geods_cli.data.lasa_names()``), EF / first / second order, several seeds (each a
fresh 4/3 split), the evaluation metrics plus the grid stability check of
:mod:`geods_cli.tables.stability`; one table (a row per shape, a summary line with wins on DTWD
and mean ranks) and a streamline figure per shape.

Units. LASA positions are in mm (extent ≈ 50 mm for every shape, speeds up to ≈ 70 mm/s). The
models are not scale invariant in practice: ψ's tanh layers (PyTorch default initialisation)
saturate on inputs of tens of units, the EF's random Fourier features have a fixed lengthscale
(1.5), and Adam's step (lr 1e-2) is absolute in parameter space. The benchmark therefore trains
in scaled units, ``x_train = length_scale × x_mm`` (default 0.1: centimetres, an extent of ≈ 5
like the arm's joint-space demonstrations in radians), with velocities and accelerations scaled
alike and time unchanged, so every trained DS is a DS in mm after the change of units. Metrics are
converted back (DTWD and RMSE ÷ length_scale, CS is scale free) and reported in mm. Measured on
``lasa/Angle`` (first order, 1500 epochs, split seed 0): DTWD (paper_code) 64.6 mm trained in mm,
51.0 mm in cm, 409 mm in dm — see the README.

Second order on LASA: the plain model stalls, the deployed one converges. The LASA recordings
stop at the target while still moving: the last kept sample of a demonstration has |ẋ| = 4.9 mm/s
(median over the 210 demonstrations; 17 mm/s for Angle_1; 156/210 end faster than 10 % of their
peak speed), often still accelerating towards x*. A second-order DS with its equilibrium at (x*, 0)
cannot reproduce that, and the fit brakes with the geometry: ψ grows a steep wall around the
attractor (|∇ψ| = 10–90 for Angle at the stalled states) where the pull G⁻¹K(x − x*) is divided
by 1 + |∇ψ|², and K's smaller eigenvalue collapses (0.009–0.03 for Angle; first order: 3.7). V
decreases along every stalled rollout, but most grid starts are still short of x* after 300 s
(Angle, split seed 0, Euclidean damping: 95/100, up to 3.5 cm away). The paper's remedy for
second-order DS in LfD, directional dissipation toward a first-order model of the same task
(``deploy`` in the protocol, :mod:`geods_cli.tables.deploy`), is a column of the table measured
without retraining: the same Angle model with λ_dir = 20 sends 0/100 starts astray. The grid
check integrates at dt = 0.002: at 0.01 semi-implicit Euler blows up where ψ is steep (Angle,
Theorem-1 damping + directional dissipation: 5/100 starts at dt 0.01, 0/100 at 0.002, the slowest
settling after 90 s); ``refine`` re-runs the deployed model's failed starts at dt 0.0005, where
most of its blow-ups vanish (seed 0, before the settling tail below: 32 → 8,
:mod:`geods_cli.tables.followup`). Incremental learning (``init_from`` the first-order run) keeps K large
but not the wall away (Sshape 97/100 stalled). ``stability_diverged`` and
``stability_max_settle_time`` in the job records separate blow-ups from stalls and say how slow
the slowest start is.

The protocol therefore trains the second order with ``data.settle_tail=0.05``: the last 5 % of
each training demonstration's path is retimed to come to rest at x*
(:func:`geods_cli.data.preprocess.settle_tail`; positions kept, test demonstrations and metrics
untouched). Seed 0, all 30 shapes (README): the deployed second order fails on 14/3000 grid
starts (32 without the tail), 6 at 3000 s (26), 6 at dt 0.0005 (8; NShape 5, WShape 1), its DTWD
about unchanged (lower on 14 of 30); the plain second order's DTWD is lower on 20 of 30 and none
of its evaluation rollouts blows up any more (NShape 2.3e7 → 1154 mm), while its stalls grow
(1273 → 1702). The first order keeps the raw recordings: with the tail its stalls grow (10
shapes: 161 → 235 of 1000 starts; Spoon 0 → 39, Zshape 0 → 19).

Those counts of the deployed column are the discretised system's: the directional term's
−λ_dir ẋ/|ẋ| is Coulomb friction, which in the exact flow holds a start at rest wherever the second
order's pull there opposes f₁ by more than 90° (seed 0: 593 of the 3000 grid starts; explicit
steps creep out of that set at a speed ∝ dt). The table counts them (``[s held]``,
:meth:`~geods_cli.dynamics.modifiers.DirectionalDissipation.stuck_at_rest`);
``deploy.speed_scale`` smooths the unit vector so that no start is held (README).

First order on LASA: slow, never stuck. Its grid failures are starts where K(x − x*) is parallel
to a steep ∇ψ and the speed is |K(x − x*)|/(1 + |∇ψ|²) (:mod:`geods_cli.tables.followup`). The
``speed_floor`` column deploys the same model reparametrised in time, never slower than
ρ|K(x − x*)| (:class:`~geods_cli.dynamics.modifiers.SpeedFloor`, ρ = 0.02): same paths, same
Lyapunov function, test RMSE within 4 % of the trained model's, 0/3000 failed grid starts on
seed 0 (README).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from geods_cli.errors import DataError
from geods_cli.tables.jobs import STABILITY as STABILITY_FILE, stability_file
from geods_cli.tables.schema import ExperimentConfig

__all__ = ["scaled_folder", "ensure_scaled", "lasa_experiment", "to_mm", "stability_note", "STABILITY_FILE"]

_LINEAR = ("rmse_paper_code", "rmse_paper_text", "dtwd_paper_code", "dtwd_paper_text", "final_distance",
           "stability_threshold", "stability_max_final_distance")
_QUADRATIC = ("final_loss", "first_loss", "test_mse")


def scaled_folder(shape: str, data_root: Path, length_scale: float) -> Path:
    """``<data_root>/lasa_x<length_scale>/<Shape>``."""
    return Path(data_root) / f"lasa_x{length_scale:g}" / shape


def ensure_scaled(shape: str, data_root: Path, length_scale: float) -> Path:
    """Write (once) the dataset folder of ``lasa/<shape>`` in units of ``length_scale`` × mm."""
    from geods_cli.data import lasa_dataset, save_dataset
    from geods_cli.data.dataset import Dataset, load_dataset

    folder = scaled_folder(shape, data_root, length_scale)
    if (folder / "dataset.yaml").is_file():
        ds = load_dataset(folder)
        if ds.meta.get("length_scale") == length_scale and ds.meta.get("shape") == shape:
            return folder
        raise DataError(f"{folder} holds another dataset; delete it to let geods regenerate it")
    src = lasa_dataset(f"lasa/{shape}")
    k = float(length_scale)
    trajs = [tr.replace(x=tr.x * k, v=tr.v * k, a=None if tr.a is None else tr.a * k) for tr in src.trajectories]
    units = "cm" if k == 0.1 else ("mm" if k == 1.0 else f"{k:g} mm")
    meta = {**src.meta, "length_scale": k, "source_units": "mm",
            "note": f"LASA positions, velocities and accelerations multiplied by {k:g} (time unchanged)"}
    ds = Dataset(name=f"lasa/{shape}", dim=src.dim, trajectories=trajs, attractor=src.attractor * k, units=units,
                 source=src.source, meta=meta)
    return save_dataset(ds, folder)


def lasa_experiment(exp: ExperimentConfig, data_root: str) -> tuple[ExperimentConfig, list[str], dict[str, dict]]:
    """The experiment with one row per shape (``dataset=<scaled folder>``), the shapes, and the
    per-row info recorded in every job (``length_scale``, ``shape``)."""
    from geods_cli.data import lasa_names
    from geods_cli.data.lasa import LASA_PREFIX

    assert exp.lasa is not None
    all_shapes = [n[len(LASA_PREFIX):] for n in lasa_names()]
    by_lower = {s.lower(): s for s in all_shapes}
    shapes = []
    for s in exp.lasa.shapes or all_shapes:
        s = s[len(LASA_PREFIX):] if s.startswith(LASA_PREFIX) else s
        if s.lower() not in by_lower:
            raise DataError(f"unknown LASA shape '{s}'; choose from {', '.join(all_shapes)}")
        shapes.append(by_lower[s.lower()])
    k = exp.lasa.length_scale
    rows = {}
    for s in shapes:
        folder = ensure_scaled(s, Path(data_root), k)
        rows[s] = [f"dataset={folder}"]
    info = {s: {"length_scale": k, "shape": s} for s in shapes}
    return replace(exp, rows=rows), shapes, info


def stability_note(exp: ExperimentConfig) -> str:
    """The grid-check settings, for the table's caption (horizon, step, integrator)."""
    from geods_cli.dynamics.modifiers import PULL_ALLOWANCE

    st = exp.stability
    if not st.enabled:
        return ""
    method = st.method or "explicit Euler (1st order) / semi-implicit Euler (2nd order)"
    note = (f"Grid check: {st.grid}×{st.grid} starts, {st.horizon:g} s from rest, dt {st.dt:g} s, {method}, "
            "no modifier (the trained system as is)")
    from geods_cli.tables.builders import METHOD_LABEL

    name = lambda m: METHOD_LABEL.get(m, m)  # noqa: E731
    deployed = []
    sf, d = exp.speed_floor, exp.deploy
    if sf.enabled:
        deployed.append(f"{name(sf.label)}: the {name(sf.base)} model never slower than {sf.floor:g} × |K(x − x*)| "
                        "(same paths, time reparametrised)")
    if d.enabled:
        deployed.append(f"{name(d.label)}: the {name(d.base)} model of the same split plus directional dissipation "
                        f"toward its {name(d.reference)} model, λ_dir = {d.directional:g}"
                        + (" inside G⁻¹" if d.in_metric else "")
                        + (" (unit vectors in the metric G)" if d.norm == "metric" else "")
                        + (f", not raising the energy above {d.energy_cap:g} × the training data's largest"
                           if d.energy_cap is not None else "")
                        + (f", nor below {d.energy_floor:g} × that energy (no cycle through x*'s neighbourhood)"
                           if d.energy_floor is not None else "")
                        + (f", its power at most {d.descent_budget:g} (× the data's largest V over {name(d.reference)}'s "
                           "largest potential φ₁) times the rate φ₁ falls (V + κφ₁ never rises: no cycle)"
                           if d.descent_budget is not None else "")
                        + (f", ẋ/|ẋ| smoothed at {d.speed_scale:g} × the data's median speed"
                           if d.speed_scale is not None else "")
                        + (f", its push along f₁ without an uphill part at rest (gate at {d.gate_at_rest:g} × that speed)"
                           if d.gate_at_rest is not None and d.gate_mode == "push" else "")
                        + (f", the base's pull against f₁ at rest capped at {PULL_ALLOWANCE:g} × the push (gate at {d.gate_at_rest:g} × that speed)"
                           if d.gate_at_rest is not None and d.gate_mode == "pull" else "")
                        + (f", its test rollouts in {d.eval_substeps} steps per sample" if d.eval_substeps != 1 else ""))
    if deployed:
        note += ", except (no retraining) " + "; ".join(deployed)
    return note + "."


def to_mm(record: dict) -> dict:
    """A job record with lengths converted back from training units to mm."""
    k = record.get("info_length_scale")
    if not k:
        return dict(record)
    out = dict(record)
    for key in _LINEAR:
        if out.get(key) is not None:
            out[key] = float(out[key]) / k
            if f"{key}_std" in out and out[f"{key}_std"] is not None:
                out[f"{key}_std"] = float(out[f"{key}_std"]) / k
    for key in _QUADRATIC:
        if out.get(key) is not None:
            out[key] = float(out[key]) / k**2
    return out


def figures(records: Sequence[dict], shapes: Sequence[str], methods: Sequence[str], rep: int, out: Path) -> list[Path]:
    """A streamline figure per shape and an overview per method (for repetition ``rep``)."""
    from geods_cli import runs
    from geods_cli.tables import figures as F
    from geods_cli.tables.builders import METHOD_LABEL, fmt

    chosen = {(r["row"], r["method"]): r for r in records if r.get("rep") == rep and r.get("status") == "done"}
    paths: list[Path] = []
    overview: dict[str, list] = {m: [] for m in methods}
    cache: dict = {}
    for shape in shapes:
        panels = []
        for m in methods:
            r = chosen.get((shape, m))
            if r is None:
                panels.append((m, None, None, None, ""))
                overview[m].append((shape, None, None, None))
                continue
            loaded = runs.load_run(r["train_run"])
            grid = stability_file(r)
            p = f = None
            if grid.is_file():
                z = np.load(grid)
                p, f = z["paths"], z["failed"]
            k = r.get("info_length_scale") or 1.0
            title = (f"{METHOD_LABEL.get(m, m)}: DTWD {fmt((r.get('dtwd_paper_code') or float('nan')) / k)} mm, "
                     f"unstable {r.get('stability_failed', '—')}/{r.get('stability_starts', '—')}")
            panels.append((m, loaded, p, f, title))
            overview[m].append((shape, loaded, p, f))
            cache[(shape, m)] = k
        scale = next((cache[(shape, m)] for m in methods if (shape, m) in cache), 1.0)
        paths += F.lasa_streamlines(shape, panels, out, scale=scale)
    for m in methods:
        ks = [cache[(s, m)] for s in shapes if (s, m) in cache]
        paths += F.lasa_overview(overview[m], out, m, scale=ks[0] if ks else 1.0)
    return paths
