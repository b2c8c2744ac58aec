"""The grid stability check against a reference, on every LASA shape: ``geods reproduce tables=[grid_check]``.

``geods reproduce tables=[grid_check] [grid_check.seed=0] [grid_check.shapes=[Angle,...]] [docs_dir=docs/results]``

For each shape it trains the first and the second order (``geods train dataset=lasa/<Shape>
model=first_order|second_order train=fast``, one seed; cached under ``jobs_dir/grid_check/<Shape>/``),
and for three forms (the trained first order, its deployed form with the speed floor, the deployed
second order with directional dissipation; :func:`geods_cli.deployment.deploy` with the default
:class:`~geods_cli.config.DeploySpec`) runs the grid check of :func:`geods_cli.stability.stability_check`
three ways:

* ``new``: the default check (Dormand–Prince 5(4) under ``accuracy`` × the threshold, arrived
  starts out of the batch by their Lyapunov certificate);
* ``reference``: the same integrator at ``reference_accuracy`` × the threshold, every start to the
  horizon (``early_exit=False``: no certificate involved);
* ``fixed``: the fixed-step check (``method="fixed", early_exit=False``: explicit Euler for the
  first order, semi-implicit Euler for the second, at ``dt``, every start to the horizon).

Each (shape, form)'s per-start verdicts, final distances and seconds are kept in
``jobs_dir/grid_check/<Shape>/checks-<key>/<form>.npz`` (written atomically; a rerun reuses them,
so an interrupted table continues where it stopped). The table (``grid_check.{md,tex,csv}``,
``grid_check_shapes.csv``, ``grid_check_disagreements.csv``) lists, per form, the starts where the
new and the fixed-step check disagree with the reference, and the seconds of each.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

FORMS = ("first_order", "first_order_deployed", "second_order_deployed")
FORM_LABEL = {"first_order": "first order (trained)", "first_order_deployed": "first order, deployed (speed floor)",
              "second_order_deployed": "second order, deployed (directional dissipation)"}
CHECKS = ("new", "reference", "fixed")
SETTINGS = ("grid", "margin", "tol", "horizon", "dt")
SHAPE_COLUMNS = ("shape", "form", "starts", "threshold", "failed_reference", "failed_new", "failed_fixed",
                 "new_vs_reference", "fixed_vs_reference", "reference_fixed_step_starts", "reference_fixed_step_from",
                 "seconds_new",
                 "seconds_reference", "seconds_fixed")
"""``grid_check_shapes.csv``: one row per (shape, form), in this order."""
CASE_COLUMNS = ("check", "shape", "form", "start", "x0", "y0", "verdict", "reference_verdict", "distance",
                "reference_distance", "threshold")
"""``grid_check_disagreements.csv``: one row per start where a check's verdict differs from the reference's."""


REFERENCE_NOTE = (
    "The reference is the check's own Dormand–Prince 5(4) integrator with its local error tolerance at "
    "{reference:g} × the threshold (the new check: {accuracy:g}), every start run to the horizon with no early exit, "
    "so no arrival certificate is involved. An error-controlled integrator that tight follows the continuous "
    "system's path to far below the threshold, so its verdict at the horizon is the continuous system's; "
    "the fixed step has no error control, and the new check's verdict rests on its coarser tolerance and "
    "its certificate.")
"""The page's statement of what the reference is (formatted with the two accuracies)."""


def reference_note(cfg) -> str:
    """What the reference of ``cfg`` (a :class:`~geods_cli.tables.schema.GridCheckTableConfig`) is, for the page."""
    text = REFERENCE_NOTE.format(reference=cfg.reference_accuracy, accuracy=cfg.accuracy)
    if cfg.reference_certified:
        forms = ", ".join(FORM_LABEL[f] for f in cfg.reference_certified)
        text += (f" Except for the {forms}: its reference keeps the early exit (a start stops once its Lyapunov "
                 "certificate proves arrival, a proof for the exact flow), because its field switches direction near "
                 "x*, where an error-controlled integrator at this tolerance needs steps too small to reach the "
                 "horizon within the check's step budget; for it the comparison tests the new check's tolerance, "
                 "not its certificate.")
    return text


@dataclass(frozen=True)
class FormChecks:
    """The three checks of one (shape, form): per check, the per-start verdicts (``failed``, True =
    not within the threshold at the horizon), the final distances to x* and the seconds;
    ``reference_fixed_step``: starts the reference's integrator ran out of steps on and finished at
    the fixed step (:func:`geods_cli.stability.stability_check`'s fallback), from the time
    ``reference_fixed_step_from`` (s; inf when none)."""

    shape: str
    form: str
    starts: np.ndarray      # (S, d)
    threshold: float
    failed: dict            # check -> (S,) bool
    distance: dict          # check -> (S,) float
    seconds: dict           # check -> float
    reference_fixed_step: int = 0
    reference_fixed_step_from: float = float("inf")

    def to_npz(self) -> dict:
        out = {"starts": self.starts, "threshold": np.float64(self.threshold),
               "reference_fixed_step": np.int64(self.reference_fixed_step),
               "reference_fixed_step_from": np.float64(self.reference_fixed_step_from)}
        for c in CHECKS:
            out[f"failed_{c}"], out[f"distance_{c}"] = self.failed[c], self.distance[c]
            out[f"seconds_{c}"] = np.float64(self.seconds[c])
        return out

    @classmethod
    def from_npz(cls, shape: str, form: str, z) -> "FormChecks":
        return cls(shape, form, np.asarray(z["starts"]), float(z["threshold"]),
                   {c: np.asarray(z[f"failed_{c}"], bool) for c in CHECKS},
                   {c: np.asarray(z[f"distance_{c}"], float) for c in CHECKS},
                   {c: float(z[f"seconds_{c}"]) for c in CHECKS}, int(z["reference_fixed_step"]),
                   float(z["reference_fixed_step_from"]))


def check_settings(cfg, protocol) -> dict:
    """The grid check's settings: ``cfg``'s (a :class:`~geods_cli.tables.schema.GridCheckTableConfig`)
    where given, else the LASA protocol's ``stability`` section (``protocol``)."""
    return {k: (getattr(protocol, k) if getattr(cfg, k) is None else getattr(cfg, k)) for k in SETTINGS}


def _key(payload) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:10]


def _train_overrides(shape: str, model: str, cfg) -> list[str]:
    return [f"dataset=lasa/{shape}", f"model={model}", "train=fast", "train.threads=1", f"seed={cfg.seed}", *cfg.train]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def trained_run(shape: str, model: str, cfg, root: Path) -> Path:
    """The finished ``geods train`` run of ``model`` on ``shape`` under ``root/<shape>/``, trained now
    if not there. It is trained in a temporary folder beside its place and moved there when
    finished, so the folder exists only for a finished run; the temporary folders of killed runs
    are removed first."""
    from dataclasses import replace

    from geods_cli.compose import compose_typed
    from geods_cli.config import TrainConfig, to_dict
    from geods_cli.tasks import run_train

    train = compose_typed(TrainConfig, "train", _train_overrides(shape, model, cfg))
    # the key of the whole resolved config, defaults included (as a table job's): other code, another run
    final = root / shape / f"{model}-{_key(to_dict(replace(train, run_dir=None, name='', resume=None)))}"
    if (final / "metrics.json").is_file():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    for stale in final.parent.glob(f".{final.name}.*.tmp"):
        pid = stale.name[len(final.name) + 2:-4]
        if not pid.isdigit() or not _pid_alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    run_train(replace(train, run_dir=str(tmp)), progress=False)
    if not (tmp / "metrics.json").is_file():
        raise RuntimeError(f"grid_check: the training of {model} on {shape} left no metrics.json in {tmp}")
    os.replace(tmp, final)
    return final


def run_checks(system, points: np.ndarray, settings: dict, accuracy: float, reference_accuracy: float,
               shape: str = "", form: str = "", certified: bool = False) -> FormChecks:
    """The new, reference and fixed-step grid checks of ``system`` on the data ``points``, one torch
    thread; ``certified``: the reference keeps the early exit (a start stops once its Lyapunov
    certificate proves arrival) instead of running every start to the horizon."""
    import torch

    from geods_cli.stability import stability_check

    att = np.asarray(torch.as_tensor(system.attractor, dtype=torch.float64).detach()).reshape(-1)
    kw = dict(grid=settings["grid"], margin=settings["margin"], tol=settings["tol"], horizon=settings["horizon"],
              dt=settings["dt"])
    variants = {"new": dict(accuracy=accuracy),
                "reference": dict(accuracy=reference_accuracy, early_exit=bool(certified)),
                "fixed": dict(method="fixed", early_exit=False)}
    failed, distance, seconds, handed = {}, {}, {}, np.array([])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for check, extra in variants.items():
            t = time.perf_counter()
            res = stability_check(system, points, **kw, **extra)
            seconds[check] = time.perf_counter() - t
            if check == "reference":  # the starts its integrator ran out of steps on, finished at the fixed step
                handed = res.fixed_from[np.isfinite(res.fixed_from)]
            d = np.linalg.norm(res.final - att, axis=-1)
            failed[check], distance[check] = np.asarray(res.failed, bool), np.where(np.isfinite(d), d, np.inf)
    finally:
        torch.set_num_threads(threads)
    return FormChecks(shape, form, np.asarray(res.starts), float(res.threshold), failed, distance, seconds,
                      int(handed.size), float(handed.min()) if handed.size else float("inf"))


def disagreements(checks: FormChecks, check: str) -> list[dict]:
    """The starts where ``check``'s verdict differs from the reference's, as :data:`CASE_COLUMNS` rows."""
    ref, other = checks.failed["reference"], checks.failed[check]
    verdict = {True: "failed", False: "reached"}
    rows = []
    for i in np.flatnonzero(ref != other):
        x0 = checks.starts[i]
        rows.append({"check": check, "shape": checks.shape, "form": checks.form, "start": int(i), "x0": float(x0[0]),
                     "y0": float(x0[1]) if len(x0) > 1 else "", "verdict": verdict[bool(other[i])],
                     "reference_verdict": verdict[bool(ref[i])], "distance": float(checks.distance[check][i]),
                     "reference_distance": float(checks.distance["reference"][i]), "threshold": checks.threshold})
    return rows


def shape_row(checks: FormChecks) -> dict:
    """The :data:`SHAPE_COLUMNS` row of one (shape, form)."""
    f, s = checks.failed, checks.seconds
    return {"shape": checks.shape, "form": checks.form, "starts": int(len(f["reference"])), "threshold": checks.threshold,
            "failed_reference": int(f["reference"].sum()), "failed_new": int(f["new"].sum()),
            "failed_fixed": int(f["fixed"].sum()), "new_vs_reference": int((f["new"] != f["reference"]).sum()),
            "fixed_vs_reference": int((f["fixed"] != f["reference"]).sum()),
            "reference_fixed_step_starts": int(checks.reference_fixed_step),
            "reference_fixed_step_from": checks.reference_fixed_step_from,
            "seconds_new": s["new"], "seconds_reference": s["reference"], "seconds_fixed": s["fixed"]}


def summary_rows(rows: Sequence[dict]) -> list[dict]:
    """Per form (in :data:`FORMS` order): shapes, starts, disagreements with the reference, failed
    counts, total and median seconds of each check and the ratio fixed / new (of the totals)."""
    out = []
    for form in FORMS:
        sel = [r for r in rows if r["form"] == form]
        if not sel:
            continue
        s = {"form": form, "shapes": len(sel), "starts": sum(r["starts"] for r in sel)}
        for k in ("new_vs_reference", "fixed_vs_reference", "failed_reference", "failed_new", "failed_fixed",
                  "reference_fixed_step_starts"):
            s[k] = sum(r[k] for r in sel)
        s["reference_fixed_step_from"] = min(r["reference_fixed_step_from"] for r in sel)
        for c in CHECKS:
            times = [r[f"seconds_{c}"] for r in sel]
            s[f"total_{c}"], s[f"median_{c}"] = float(sum(times)), float(statistics.median(times))
        s["ratio_fixed_new"] = s["total_fixed"] / s["total_new"] if s["total_new"] > 0 else float("inf")
        out.append(s)
    return out


def _verdicts_md(cases: Sequence[dict], limit: int | None = None) -> str:
    from geods_cli.report import markdown_table

    header = ["shape", "form", "start", "x0", "verdict", "reference", "final distance", "reference's", "threshold"]
    body = [[c["shape"], c["form"], str(c["start"]),
             f"({c['x0']:.3g}, {c['y0']:.3g})" if c["y0"] != "" else f"{c['x0']:.3g}", c["verdict"],
             c["reference_verdict"], f"{c['distance']:.3g}", f"{c['reference_distance']:.3g}",
             f"{c['threshold']:.3g}"] for c in cases[:limit]]
    more = f"\n\n… and {len(cases) - limit} more (all in grid_check_disagreements.csv)" if limit and len(cases) > limit else ""
    return markdown_table(header, body).rstrip("\n") + more


def write_table(results: Sequence[FormChecks], out: Path, settings: dict, accuracy: float,
                reference_accuracy: float) -> Path:
    """``grid_check.{md,tex,csv}`` (the per-form summary), ``grid_check_shapes.csv`` (every
    (shape, form)'s counts and seconds) and ``grid_check_disagreements.csv`` in ``out``."""
    from geods_cli.report import markdown_table

    out.mkdir(parents=True, exist_ok=True)
    rows = [shape_row(c) for c in results]
    cases = [d for c in results for check in ("new", "fixed") for d in disagreements(c, check)]
    summary = summary_rows(rows)
    for name, columns, data in (("grid_check_shapes.csv", SHAPE_COLUMNS, rows),
                                ("grid_check_disagreements.csv", CASE_COLUMNS, cases)):
        with open(out / name, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, columns)
            w.writeheader()
            w.writerows(data)
    if summary:
        with open(out / "grid_check.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, list(summary[0]))
            w.writeheader()
            w.writerows(summary)
    header = ["form", "shapes", "starts", "failed (reference)", "new ≠ reference", "fixed ≠ reference",
              "new s (total / median)", "reference s (total / median)", "fixed s (total / median)", "fixed / new"]
    body = [[FORM_LABEL[s["form"]], str(s["shapes"]), str(s["starts"]), str(s["failed_reference"]),
             str(s["new_vs_reference"]), str(s["fixed_vs_reference"]),
             f"{s['total_new']:.1f} / {s['median_new']:.2f}", f"{s['total_reference']:.1f} / {s['median_reference']:.2f}",
             f"{s['total_fixed']:.1f} / {s['median_fixed']:.2f}", f"{s['ratio_fixed_new']:.1f}x"] for s in summary]
    shapes = len({r["shape"] for r in rows})
    n_new = sum(s["new_vs_reference"] for s in summary)
    n_fixed = sum(s["fixed_vs_reference"] for s in summary)
    n_starts = sum(s["starts"] for s in summary)
    lead = (f"On {shapes} shapes × {len(summary)} forms ({n_starts} grid starts), the new check's verdict differs "
            f"from the reference's at {n_new} starts, the fixed-step check's at {n_fixed}.")
    new_cases = [c for c in cases if c["check"] == "new"]
    fixed_cases = [c for c in cases if c["check"] == "fixed"]
    handed = sum(s["reference_fixed_step_starts"] for s in summary)
    text = [lead, "", markdown_table(header, body).rstrip("\n"), "",
            f"Grid {settings['grid']}×{settings['grid']}, margin {settings['margin']:g}, threshold "
            f"{settings['tol']:g} × the data's extent, horizon {settings['horizon']:g} s, dt {settings['dt']:g} s (the "
            f"fixed step; the adaptive integrator's first step); new check: accuracy {accuracy:g} of the threshold, "
            f"reference: {reference_accuracy:g}. Seconds are wall seconds of each check on one thread; fixed / new is the "
            "ratio of their totals. A final distance is the distance to x* at the horizon, or, for a check that takes "
            "arrived starts out (the new one, a certified reference), at the certified arrival.",
            ""]
    if handed:
        def where(form):
            return ", ".join(f"{r['shape']} {r['reference_fixed_step_starts']}" for r in rows
                             if r["form"] == form and r["reference_fixed_step_starts"])

        parts = [f"{FORM_LABEL[s['form']]}: {s['reference_fixed_step_starts']} of {s['starts']} starts ({where(s['form'])}), "
                 f"from t = {s['reference_fixed_step_from']:.3g} s on" for s in summary if s["reference_fixed_step_starts"]]
        text += ["The reference's integrator ran out of steps (the check's cap: half the horizon's fixed steps) on some "
                 "starts and finished them at the fixed step from where it stopped; past that time those verdicts are "
                 "not error-controlled (reference_fixed_step_starts and _from in grid_check_shapes.csv): "
                 + "; ".join(parts) + ".", ""]
    text += ["### New check vs reference", "",
             "None: every verdict of the new check is the reference's." if not new_cases else _verdicts_md(new_cases),
             "", "### Fixed-step check vs reference", "",
             "None: every verdict of the fixed-step check is the reference's." if not fixed_cases
             else _verdicts_md(fixed_cases, limit=60)]
    per_shape_header = ["shape", *[FORM_LABEL[f].split(" (")[0] + ": failed ref / new≠ / fixed≠" for f in FORMS]]
    by_shape: dict = {}
    for r in rows:
        by_shape.setdefault(r["shape"], {})[r["form"]] = r
    per_shape = [[shape, *[(f"{d[f]['failed_reference']} / {d[f]['new_vs_reference']} / {d[f]['fixed_vs_reference']}"
                            if f in d else "–") for f in FORMS]] for shape, d in by_shape.items()]
    text += ["", "### Per shape", "", markdown_table(per_shape_header, per_shape).rstrip("\n")]
    (out / "grid_check.md").write_text("\n".join(text) + "\n", encoding="utf-8")
    tex = ["\\begin{tabular}{l" + "r" * (len(header) - 1) + "}", " & ".join(header).replace("≠", "$\\neq$") + " \\\\",
           "\\hline"]
    tex += [" & ".join(body_row) + " \\\\" for body_row in body]
    (out / "grid_check.tex").write_text("\n".join([*tex, "\\end{tabular}", ""]), encoding="utf-8")
    return out


def _systems(first: Path, second: Path):
    from geods_cli import runs
    from geods_cli.config import DeploySpec
    from geods_cli.deployment import deploy

    f, s = runs.load_run(first), runs.load_run(second)
    return [("first_order", f, f.model), ("first_order_deployed", f, deploy(f, DeploySpec()).system),
            ("second_order_deployed", s, deploy(s, DeploySpec()).system)]


def shape_checks(shape: str, cfg, settings: dict, root: Path) -> list[FormChecks]:
    """The three forms' checks of ``shape`` (trained and checked now, or read from ``root``)."""
    from geods_cli.tables.atomic import write_atomic

    first, second = (trained_run(shape, m, cfg, root) for m in ("first_order", "second_order"))
    key = _key({"runs": [first.name, second.name], "settings": settings, "accuracy": cfg.accuracy,
                "reference_accuracy": cfg.reference_accuracy})
    certified = set(cfg.reference_certified)
    folder = root / shape / f"checks-{key}"
    folder.mkdir(parents=True, exist_ok=True)
    out, systems = [], None
    for form in FORMS:
        path = folder / (f"{form}_certified.npz" if form in certified else f"{form}.npz")
        if path.is_file():
            with np.load(path) as z:
                out.append(FormChecks.from_npz(shape, form, z))
            continue
        systems = systems or {name: (run, system) for name, run, system in _systems(first, second)}
        run, system = systems[form]
        pts = np.concatenate([t.x for t in (*run.train.trajectories, *run.test.trajectories)])
        res = run_checks(system, pts, settings, cfg.accuracy, cfg.reference_accuracy, shape, form, form in certified)
        write_atomic(path, lambda fh, res=res: np.savez(fh, **res.to_npz()))
        out.append(res)
    return out


def run_grid_check(cfg, protocol, jobs_root: Path, out: Path) -> tuple[Path, list[FormChecks], dict]:
    """Every shape of ``cfg`` (a :class:`~geods_cli.tables.schema.GridCheckTableConfig`; empty:
    all 30) checked three ways, one line per shape on stderr; the table in ``out``
    (:func:`write_table`). ``protocol``: the LASA protocol's ``stability`` section, for the
    settings ``cfg`` leaves out. An interrupt keeps the shapes done so far in the table, then
    re-raises. Returns (out, the checks, the settings)."""
    from geods_cli.data.lasa import lasa_shapes

    settings = check_settings(cfg, protocol)
    shapes = list(cfg.shapes) or lasa_shapes()
    root = Path(jobs_root) / "grid_check"
    results: list[FormChecks] = []
    try:
        for i, shape in enumerate(shapes, 1):
            t = time.perf_counter()
            done = shape_checks(shape, cfg, settings, root)
            results += done
            rows = [shape_row(c) for c in done]
            print(f"[grid check {i}/{len(shapes)}] {shape} ({time.perf_counter() - t:.0f} s): "
                  + "; ".join(f"{r['form']}: new≠ref {r['new_vs_reference']}, fixed≠ref {r['fixed_vs_reference']}, "
                              f"{r['seconds_new']:.1f}/{r['seconds_reference']:.1f}/{r['seconds_fixed']:.1f} s"
                              for r in rows), file=sys.stderr, flush=True)
    finally:
        if results:
            write_table(results, out, settings, cfg.accuracy, cfg.reference_accuracy)
    return out, results, settings
