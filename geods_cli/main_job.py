"""The main job behind ``make run``: data → first- and second-order models → evaluation → summary.

Runs the same commands a user would type (``geods generate``, ``geods train``, ``geods evaluate``)
on the shipped default (the paper's ``arm2_demo1`` set, row a of its table) and writes
``runs/main/<timestamp>/`` with a metrics table (Markdown, LaTeX, CSV) beside the published
numbers and a comparison figure. Extra ``key=value`` arguments are passed to both trainings
(e.g. ``python -m geods_cli.main_job dataset=arm2_demo3``).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from geods_cli import runs
from geods_cli.cli import run_command
from geods_cli.errors import GeodsError

# DESIGN.md §4, row a (arm2_demo1): mean, std
PUBLISHED = {
    "first_order": {"rmse": (0.40, 0.20), "cs": (0.01, None), "dtwd": (0.20, 0.16)},
    "second_order": {"rmse": (0.02, 0.00), "cs": (0.01, None), "dtwd": (0.15, 0.06)},
}


def main(argv: list[str]) -> Path:
    dataset = next((a.split("=", 1)[1] for a in argv if a.startswith("dataset=")), "arm2_demo1")
    extra = [a for a in argv if not a.startswith("dataset=")]
    from geods_cli.data import dataset_folder

    if dataset.startswith("arm2") and not (dataset_folder(dataset) / "dataset.yaml").is_file():
        run_command("generate", [f"dataset={dataset}"])
    results = {}
    for kind in ("first_order", "second_order"):
        print(f"[geods] training {kind} on {dataset}", file=sys.stderr)
        train_dir = run_command("train", [f"dataset={dataset}", f"model={kind}", *extra])
        eval_dir = run_command("evaluate", [f"run={train_dir}"])
        results[kind] = (train_dir, eval_dir, runs.read_metrics(train_dir), runs.read_metrics(eval_dir))

    out = runs.create_run_dir("main", None, dataset.replace("/", "-"))
    rows = []
    for kind, (tdir, edir, tm, em) in results.items():
        for metric in ("rmse", "cs", "dtwd"):
            pub = PUBLISHED.get(kind, {}).get(metric) if dataset == "arm2_demo1" else None
            rows.append({
                "method": kind, "metric": metric, "convention": em["convention"],
                "value": em[metric], "std_over_test": em[f"{metric}_std"],
                "published": "" if pub is None else (f"{pub[0]}±{pub[1]}" if pub[1] is not None else f"{pub[0]}"),
            })
        rows.append({"method": kind, "metric": "seconds_per_epoch", "convention": "", "value": tm["seconds_per_epoch"],
                     "std_over_test": "", "published": {"first_order": "0.003 (RTX 3090)", "second_order": "0.011 (RTX 3090)"}[kind]})
        rows.append({"method": kind, "metric": "final_loss", "convention": "", "value": tm["final_loss"],
                     "std_over_test": "", "published": {"first_order": "8.7e-5", "second_order": "1.1e-3"}[kind]})
    keys = list(rows[0])
    with (out / "summary.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)] + ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
    md += ["", *(f"- {k}: train `{t}`, evaluate `{e}`" for k, (t, e, _, _) in results.items())]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    tex = ["\\begin{tabular}{llllll}", " & ".join(keys).replace("_", "\\_") + " \\\\ \\hline"]
    tex += [" & ".join(fmt(r[k]).replace("_", "\\_").replace("±", "$\\pm$") for k in keys) + " \\\\" for r in rows]
    (out / "summary.tex").write_text("\n".join(tex + ["\\end{tabular}"]) + "\n")
    _figure(results, out)
    runs.write_metrics(out, {f"{k}_{m}": em[m] for k, (_, _, _, em) in results.items() for m in ("rmse", "cs", "dtwd")})
    print("\n".join(md[: 2 + len(rows)]))
    print(f"figures: {', '.join(str(e / 'figures') for _, e, _, _ in results.values())}")
    return out


def _figure(results, out: Path) -> None:
    from geods_cli.plots import plt, save

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 4.5), squeeze=False)
    for ax, (kind, (tdir, edir, _, em)) in zip(axes[0], results.items()):
        loaded = runs.load_run(tdir)
        roll = np.load(edir / "rollouts.npz")["x"]
        for tr in loaded.train.trajectories:
            ax.plot(*tr.x[:, :2].T, color="tab:blue", lw=1)
        for tr in loaded.test.trajectories:
            ax.plot(*tr.x[:, :2].T, color="tab:green", lw=1.5)
        for i in range(roll.shape[1]):
            ax.plot(*roll[:, i, :2].T, color="tab:red", ls="--", lw=1.2)
        ax.scatter(0, 0, marker="*", s=150, c="k", zorder=5)
        ax.set_title(f"{kind}: DTWD {em['dtwd']:.3f} ({em['convention']})", fontsize=10)
    save(fig, out / runs.FIGURES, "comparison")


if __name__ == "__main__":
    try:
        print(main(sys.argv[1:]))
    except GeodsError as err:
        print(f"geods main job: error: {err}", file=sys.stderr)
        sys.exit(2)
