"""The paper's robot table from ``geods simulate`` runs, and the runs it is built from.

:func:`robot_table` reads simulate run directories (their ``metrics.json``) and writes
``robot.md``, ``robot.tex`` and ``robot.csv``: per controller, our DTWD (mean ± std over the test
demonstrations, the authors' convention: sqrt of the minimal summed squared distance, m) and
control rate beside the paper's real-robot numbers and the DTW of the authors' stored simulation
runs (docs/design.md §4), plus the checks (converged, joint-limit violations, QP failures,
median / p99 tick). Runs of the push and obstacle scenarios get a second table (recovery,
clearance). Several nominal runs of one controller (e.g. seeds) are averaged, their std is
then over runs.

The whole experiment is ``geods reproduce tables=[robot]`` (``make reproduce-robot``; its settings:
:class:`geods_cli.tables.schema.RobotTableConfig`, the ``robot:`` section of conf/reproduce.yaml):
:func:`simulate_runs` trains with the experiment configs ``conf/experiment/franka_first_order.yaml``
and ``franka_second_order.yaml`` (the second starting from the first: incremental learning), or
reuses given train runs, and runs ``geods simulate`` for the three controllers on the runs' test
demonstrations; :func:`robot_table` writes the tables into the reproduction's folder and
:func:`results_page` the page ``docs/results/robot.md``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from geods_cli.report import csv_value
from geods_cli.report import fmt as _fmt
from geods_cli.report import markdown_table as _md
from geods_cli.report import tex_escape as _tex_escape
from geods_cli.tables import published as _published

if TYPE_CHECKING:
    from geods_cli.tables.schema import RobotTableConfig

__all__ = ["robot_table", "simulate_runs", "results_page", "PUBLISHED_REAL", "PUBLISHED_SIM", "PUBLISHED_RATE_HZ"]

CONTROLLERS = _published.ROBOT_CONTROLLERS
ORDER = dict(_published.ROBOT_ORDER)
LABEL = {"operational_space": "Operational space", "qp_ik": "QP inverse kinematics",
         "qp_id": "QP inverse dynamics"}
# The published numbers live once, in geods_cli.tables.published (docs/design.md §4).
PUBLISHED_REAL = {k: (p.mean, p.std) for k, p in _published.ROBOT_REAL.items()}
"""Paper, table "Experimental results" (real Franka): DTWD mean, std (m)."""
PUBLISHED_SIM = {k: (p.mean, p.std) for k, p in _published.ROBOT_SIM.items()}
"""The same DTW on the authors' stored simulation runs (docs/design.md §4)."""
PUBLISHED_RATE_HZ = dict(_published.ROBOT_RATE_HZ)
"""Paper: control rate of the authors' C++ controllers on the real robot (≈)."""

COLUMNS = ["controller", "order", "n_runs", "n_demos", "dtwd", "dtwd_std", "published_real", "published_real_std",
           "published_sim", "published_sim_std", "within_published_sim", "rate_hz", "published_rate_hz",
           "tick_median_us", "tick_p99_us", "converged", "limit_violations", "qp_failures",
           "torque_saturation_ticks", "final_error", "final_error_mm", "stop_cause", "train_run", "simulate_runs"]
SCENARIO_COLUMNS = ["controller", "scenario", "converged", "dtwd", "limit_violations", "qp_failures",
                    "push_peak_deviation", "push_recovery_time", "push_recovered", "obstacle_min_clearance",
                    "obstacle_collisions", "simulate_run"]


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pm(mean, std) -> str:
    return "—" if not _finite(mean) else (f"{mean:.2f} ± {std:.2f}" if _finite(std) else f"{mean:.2f}")


def _read(run_dir: Path) -> dict:
    path = Path(run_dir) / "metrics.json"
    if not path.is_file():
        from geods_cli.errors import RunError

        raise RunError(f"{run_dir} has no metrics.json; pass the directories of finished geods simulate runs")
    m = json.loads(path.read_text(encoding="utf-8"))
    if m.get("controller") not in ORDER:
        from geods_cli.errors import RunError

        raise RunError(f"{run_dir} is not a geods simulate run (metrics.json has no known 'controller')")
    m.setdefault("scenario", "nominal")
    m["_dir"] = str(run_dir)
    return m


def _tex(header: list[str], body: list[list[str]], caption: str, label: str) -> str:
    cols = "l" + "c" * (len(header) - 1)
    out = [r"\begin{table}[ht]", r"\centering", r"\resizebox{\textwidth}{!}{", rf"\begin{{tabular}}{{{cols}}}",
           r"\toprule", " & ".join(rf"\textbf{{{_tex_escape(h)}}}" for h in header) + r" \\", r"\midrule"]
    out += [" & ".join(_tex_escape(c) for c in row) + r" \\" for row in body]
    out += [r"\bottomrule", r"\end{tabular}", "}", rf"\caption{{{caption}}}", rf"\label{{{label}}}", r"\end{table}"]
    return "\n".join(out) + "\n"


def _nominal_rows(runs_: list[dict]) -> list[dict]:
    import numpy as np

    rows = []
    for ctrl in CONTROLLERS + tuple(sorted({r["controller"] for r in runs_} - set(CONTROLLERS))):
        group = [r for r in runs_ if r["controller"] == ctrl]
        vals = [float(r["dtwd"]) for r in group if _finite(r.get("dtwd"))]
        if len(vals) > 1:
            mean, std = float(np.mean(vals)), float(np.std(vals))
        elif vals:
            mean, std = vals[0], (float(group[0]["dtwd_std"]) if _finite(group[0].get("dtwd_std")) else None)
        else:
            mean = std = None

        def avg(key):
            xs = [float(r[key]) for r in group if _finite(r.get(key))]
            return float(np.mean(xs)) if xs else None

        def total(key):
            xs = [r[key] for r in group if _finite(r.get(key))]
            return int(sum(xs)) if xs else None

        real, sim = PUBLISHED_REAL.get(ctrl), PUBLISHED_SIM.get(ctrl)
        tick = avg("tick_median_us")
        rows.append({
            "controller": ctrl, "order": ORDER.get(ctrl), "n_runs": len(group),
            "n_demos": total("n_demos"), "dtwd": mean, "dtwd_std": std,
            "published_real": real and real[0], "published_real_std": real and real[1],
            "published_sim": sim and sim[0], "published_sim_std": sim and sim[1],
            "within_published_sim": (mean <= sim[0]) if (sim and mean is not None) else None,
            "rate_hz": (1e6 / tick) if tick else None, "published_rate_hz": PUBLISHED_RATE_HZ.get(ctrl),
            "tick_median_us": tick, "tick_p99_us": avg("tick_p99_us"), "converged": avg("converged"),
            "limit_violations": total("limit_violations"), "qp_failures": total("qp_failures"),
            "torque_saturation_ticks": total("torque_saturation_ticks"), "final_error": avg("final_error"),
            "final_error_mm": _final_mm(group), "stop_cause": _stop_cause(group),
            "train_run": ";".join(sorted({str(r.get("train_run", "")) for r in group})),
            "simulate_runs": ";".join(r["_dir"] for r in group),
        })
    return rows


def _final_mm(group: list[dict]) -> float | None:
    """The largest distance (mm) to x* at the end of any episode of the runs ``group``."""
    ends = [float(e["final_error"]) for r in group for e in r.get("episodes", []) if _finite(e.get("final_error"))]
    if not ends:  # a run from before per-episode records: its mean
        ends = [float(r["final_error"]) for r in group if _finite(r.get("final_error"))]
    return 1000.0 * max(ends) if ends else None


def _stop_cause(group: list[dict]) -> str:
    """Why the episodes of ``group`` ended: "converged", else each other cause with its count."""
    counts: dict[str, int] = {}
    for r in group:
        for cause, n in (r.get("stop_causes") or {}).items():
            counts[cause] = counts.get(cause, 0) + int(n)
    if not counts:
        return "—"
    if set(counts) == {"converged"}:
        return "converged"
    return ", ".join(f"{c} {n}" for c, n in counts.items() if c != "converged")


def _figure(rows: list[dict], folder: Path) -> None:
    """Grouped bars: our DTWD per controller beside the authors' simulation runs and real robot."""
    import numpy as np

    from geods_cli.plots import plt, save

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    series = [("dtwd", "dtwd_std", "ours (simulation)", "tab:orange"),
              ("published_sim", "published_sim_std", "authors' simulation runs", "tab:gray"),
              ("published_real", "published_real_std", "paper, real robot", "tab:blue")]
    w = 0.8 / len(series)
    for j, (k, ks, label, color) in enumerate(series):
        ys = [r[k] if _finite(r.get(k)) else np.nan for r in rows]
        es = [r[ks] if _finite(r.get(ks)) else 0.0 for r in rows]
        ax.bar(x + (j - 1) * w, ys, width=w, yerr=es, label=label, color=color, capsize=2)
    ax.set_xticks(x, [LABEL.get(r["controller"], r["controller"]) for r in rows], fontsize=8)
    ax.set_ylabel("DTWD [m]")
    ax.legend(fontsize=8)
    ax.set_title("Robot experiments: DTWD per controller", fontsize=9)
    save(fig, folder, "robot")


def robot_table(simulate_run_dirs: Sequence[str | Path], out_dir: str | Path, figures: bool = True) -> Path:
    """Write the robot table of ``simulate_run_dirs`` into ``out_dir``; returns ``out_dir``.

    Files: ``robot.md`` (both tables), ``robot.tex``, ``robot.csv`` (one row per controller,
    columns :data:`COLUMNS`, nominal runs), ``figures/robot.{png,pdf}`` (DTWD bars beside the
    published numbers) and, when push/obstacle runs are given, ``robot_scenarios.csv`` (one row
    per run, :data:`SCENARIO_COLUMNS`).

    Raises
    ------
    RunError
        If a directory is not a finished simulate run.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = [_read(Path(d)) for d in simulate_run_dirs]
    nominal = [m for m in metrics if m["scenario"] == "nominal"]
    others = [m for m in metrics if m["scenario"] != "nominal"]
    rows = _nominal_rows(nominal)

    header = ["Controller", "DS order", "DTWD ours (sim)", "DTWD paper (real)", "DTWD authors' sim",
              "rate ours [Hz]", "rate paper [Hz]", "tick median / p99 [µs]", "converged", "end dist. max [mm]",
              "stop cause", "limit viol.", "QP fail."]
    body = []
    for r in rows:
        c = r["controller"]
        body.append([LABEL.get(c, c), str(r["order"] or ""), _pm(r["dtwd"], r["dtwd_std"]),
                     _pm(*PUBLISHED_REAL[c]) if c in PUBLISHED_REAL else "",
                     _pm(*PUBLISHED_SIM[c]) if c in PUBLISHED_SIM else "",
                     _fmt(r["rate_hz"], 4), f"≈{PUBLISHED_RATE_HZ[c]:.0f}" if c in PUBLISHED_RATE_HZ else "",
                     f"{_fmt(r['tick_median_us'])} / {_fmt(r['tick_p99_us'])}",
                     _fmt(r["converged"]), _fmt(r["final_error_mm"]), r["stop_cause"],
                     _fmt(r["limit_violations"]), _fmt(r["qp_failures"])])
    note = ("DTWD in m: sqrt of the minimal summed squared distance between the executed end-effector path "
            "(learned phase) and the test demonstration, both subsampled by arc length to 1000 points (the "
            "authors' code); mean ± std over the test demonstrations (over runs when several). Ours: simulated "
            "Panda (pybullet, 1 kHz torque control, Python controllers); the paper's rates are its C++ "
            "controllers on the real robot. Rate = 1e6 / median tick (DS query + dynamics + solve). End dist.: "
            "the largest distance of the flange to x* at the end of an episode; stop cause: why the episodes that "
            "did not settle ended (joint_limit, singularity, torque_saturation, time_limit, stalled), with counts.")
    md = "# Robot experiments (simulated Franka)\n\n" + note + "\n\n" + _md(header, body)
    tex = _tex(header, body, "Robot experiments: DTWD (m) and control rate per controller.", "tab:robot")

    if others:
        sh = ["Controller", "scenario", "converged", "DTWD", "limit viol.", "QP fail.", "push peak dev. [m]",
              "push recovery [s]", "obstacle clearance [m]", "collisions"]
        sb = []
        srows = []
        for m in sorted(others, key=lambda m: (m["scenario"], CONTROLLERS.index(m["controller"])
                                               if m["controller"] in CONTROLLERS else 99)):
            srows.append({k: m.get(k) for k in SCENARIO_COLUMNS if k != "simulate_run"} | {"simulate_run": m["_dir"]})
            sb.append([LABEL.get(m["controller"], m["controller"]), m["scenario"], _fmt(m.get("converged")),
                       _fmt(m.get("dtwd")), _fmt(m.get("limit_violations")), _fmt(m.get("qp_failures")),
                       _fmt(m.get("push_peak_deviation")), _fmt(m.get("push_recovery_time")),
                       _fmt(m.get("obstacle_min_clearance")), _fmt(m.get("obstacle_collisions"))])
        md += "\n## Reactivity scenarios\n\n" + _md(sh, sb)
        tex += "\n" + _tex(sh, sb, "Robot experiments: push and obstacle scenarios.", "tab:robot_scenarios")
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=SCENARIO_COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in srows:
            w.writerow({k: csv_value(r.get(k)) for k in SCENARIO_COLUMNS})
        (out / "robot_scenarios.csv").write_text(buf.getvalue(), encoding="utf-8")

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: csv_value(r.get(k)) for k in COLUMNS})
    (out / "robot.md").write_text(md, encoding="utf-8")
    (out / "robot.tex").write_text(tex, encoding="utf-8")
    (out / "robot.csv").write_text(buf.getvalue(), encoding="utf-8")
    if figures:
        _figure(rows, out / "figures")
    return out


# ---------------------------------------------------------------------------- the experiment
def _train(experiment: str, extra: list[str], init_from: str | None = None) -> Path:
    """``geods train experiment=<experiment> [init_from=…] <extra>``."""
    from geods_cli.compose import compose_typed
    from geods_cli.config import TrainConfig
    from geods_cli.tasks import run_train

    ov = [f"experiment={experiment}", *extra]
    if init_from:
        ov.append(f"init_from={init_from}")
    return run_train(compose_typed(TrainConfig, "train", ov))


def _simulate(train_run: Path, controller: str, scenario: str, extra: list[str]) -> Path:
    """``geods simulate run=<train_run> controller=… scenario=… <extra>``."""
    from geods_cli.compose import compose_typed
    from geods_cli.robot.task import SimulateConfig, run_simulate_task

    ov = [f"run={train_run}", f"controller={controller}", f"scenario={scenario}", *extra]
    return run_simulate_task(compose_typed(SimulateConfig, "simulate", ov))


def simulate_runs(cfg: "RobotTableConfig") -> list[Path]:
    """The ``geods simulate`` runs the table of ``cfg`` is built from: ``cfg.simulate_runs`` as
    given, else one run per scenario × controller (in that order) on the first-order train run
    (operational_space, qp_ik) or the second-order one (qp_id), each reused when given, else
    trained (the first only when a controller needs it or the second starts from it)."""
    if cfg.simulate_runs:
        return [Path(s) for s in cfg.simulate_runs]
    first = Path(cfg.first_run) if cfg.first_run else None
    second = Path(cfg.second_run) if cfg.second_run else None
    need_second = "qp_id" in cfg.controllers
    need_first = any(ORDER[c] == 1 for c in cfg.controllers) or (second is None and need_second)
    if first is None and need_first:
        first = _train("franka_first_order", list(cfg.train))
    if second is None and need_second:
        second = _train("franka_second_order", list(cfg.train), init_from=str(first))
    return [_simulate(first if ORDER[c] == 1 else second, c, scenario, list(cfg.simulate))
            for scenario in cfg.scenarios for c in cfg.controllers]


def results_page(folder: Path, docs_dir: Path, command: str, machine: str) -> Path:
    """``<docs_dir>/robot.md`` from the table :func:`robot_table` wrote into ``folder`` and its
    figure, naming the ``command`` that wrote it and the ``machine`` it ran on."""
    from geods_cli.results_page import write_results_page

    return write_results_page(docs_dir, "robot", "Robot", command, machine,
                              [("Simulated Franka", (folder / "robot.md").read_text(encoding="utf-8"))],
                              sorted((folder / "figures").glob("robot*.png")), run_dir=folder)
