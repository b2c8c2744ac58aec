"""The main job behind ``make run``: data → first- and second-order models → evaluation → summary.

Runs the same commands a user would type (``geods generate``, ``geods train``, ``geods evaluate``)
on the shipped default (the paper's ``arm2_demo1`` set, row a of its table) and writes
``runs/main/<timestamp>/`` with a metrics table (Markdown, LaTeX, CSV) beside the published
numbers and a comparison figure. Both trainings use ``train=fast`` (the paper's optimiser, stopped
when the loss no longer improves), and the second order starts from the first-order run
(``init_from``, the paper's incremental learning). Extra ``key=value`` arguments are passed to both
trainings (e.g. ``python -m geods_cli.main_job dataset=arm2_demo3``; ``train=paper``: the paper's
full budget).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from geods_cli import runs
from geods_cli.commands import run_command
from geods_cli.errors import GeodsError
from geods_cli.report import write_tables
from geods_cli.tables import published

def main(argv: list[str]) -> Path:
    dataset = next((a.split("=", 1)[1] for a in argv if a.startswith("dataset=")), "arm2_demo1")
    extra = [a for a in argv if not a.startswith("dataset=")]
    from geods_cli.data import dataset_folder

    if dataset.startswith("arm2") and not (dataset_folder(dataset) / "dataset.yaml").is_file():
        run_command("generate", [f"dataset={dataset}"])
    preset = [] if any(a.startswith("train=") for a in extra) else ["train=fast"]
    results = {}
    for kind in ("first_order", "second_order"):
        print(f"[geods] training {kind} on {dataset}", file=sys.stderr)
        start = [f"init_from={results['first_order'][0]}"] if kind == "second_order" else []
        train_dir = run_command("train", [f"dataset={dataset}", f"model={kind}", *preset, *start, *extra])
        eval_dir = run_command("evaluate", [f"run={train_dir}"])
        results[kind] = (train_dir, eval_dir, runs.read_metrics(train_dir), runs.read_metrics(eval_dir))

    out = runs.create_run_dir("main", None, dataset.replace("/", "-"))
    row = next((r for r, name in published.ROWS.items() if name == dataset), None)  # the paper's panel, if any
    rows = []
    for kind, (tdir, edir, tm, em) in results.items():
        for metric in ("rmse", "cs", "dtwd"):
            pub = published.EVALUATION[row][metric][kind].text() if row else ""
            rows.append({"method": kind, "metric": metric, "convention": em["convention"], "value": em[metric],
                         "std_over_test": em[f"{metric}_std"], "published": pub})
        for key in ("check_reached", "check_reached_deployed"):  # the grid-start check (plain, deployed)
            if key in em:
                rows.append({"method": kind, "metric": key.replace("check_", "grid starts ").replace("_", " "),
                             "convention": "", "value": em[key], "std_over_test": "", "published": ""})
        for quantity in ("seconds_per_epoch", "final_loss"):
            pub = published.TRAINING[kind][quantity]
            rows.append({"method": kind, "metric": quantity, "convention": "", "value": tm[quantity],
                         "std_over_test": "", "published": f"{pub.mean:g} ({published.TRAINING_MACHINE})"})
    keys = list(rows[0])
    write_tables(out, "summary", rows, keys)
    links = [f"- {k}: train `{t}`, evaluate `{e}`" for k, (t, e, _, _) in results.items()]
    with (out / "summary.md").open("a") as fh:
        fh.write("\n" + "\n".join(links) + "\n")
    _figure(results, out)
    runs.write_metrics(out, {f"{k}_{m}": em[m] for k, (_, _, _, em) in results.items() for m in ("rmse", "cs", "dtwd")})
    print((out / "summary.md").read_text().split("\n- ")[0].rstrip())
    print(f"figures: {', '.join(str(e / 'figures') for _, e, _, _ in results.values())}")
    return out


def _figure(results, out: Path) -> None:
    """The comparison figure: per model, its demonstrations and test rollouts (first two
    coordinates, the data's units) with their DTWD."""
    from geods_cli.plots import demonstrations_and_rollouts, plt, save

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 4.5), squeeze=False)
    for ax, (kind, (tdir, edir, _, em)) in zip(axes[0], results.items()):
        loaded = runs.load_run(tdir)
        roll = np.load(edir / "rollouts.npz")["x"]
        demonstrations_and_rollouts(ax, loaded.train, loaded.test, roll, loaded.attractor)
        ax.set_title(f"{kind.replace('_', ' ')}: DTWD {em['dtwd']:.3f} ({em['convention']})", fontsize=10)
    fig.suptitle(f"{next(iter(results.values()))[2]['dataset']}: learned DS against the demonstrations", fontsize=11)
    save(fig, out / runs.FIGURES, "comparison")


if __name__ == "__main__":
    try:
        print(main(sys.argv[1:]))
    except GeodsError as err:
        print(f"geods main job: error: {err}", file=sys.stderr)
        sys.exit(2)
