"""One LASA shape's 2nd + dir. diss. deployment measured again with other settings (docs/reproduction.md, session 30).

The table's deployed column is measured by ``geods lasa`` for every shape with the settings of
``conf/protocol/lasa.yaml`` (``deploy:``). To see what one setting does on one shape without a sweep,
this rebuilds that shape's deployment from the cached base jobs of a seed (the second-order job and
its first-order reference under ``runs/tables/jobs/lasa/<shape>/``) and measures it, evaluation and
grid check, with the protocol's values except those given on the command line.

Usage, from the repository root (each option defaults to the protocol's value):

    .venv/bin/python docs/analysis/deploy_probe.py Snake runs/tables/jobs/lasa/Snake/second_order/rep0-033f3823 \\
        runs/tables/jobs/lasa/Snake/first_order/rep0-aba94647 --descent-budget none

It writes ``metrics.json`` and ``stability.npz`` into ``runs/probes/<shape>-<stamp>/`` (a new folder each
run) and prints the record's stability and ``paper_code`` metrics.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import yaml


def _value(text: str) -> float | None:
    return None if text.lower() in ("none", "null") else float(text)


PROTOCOL = Path(__file__).resolve().parents[2] / "conf" / "protocol" / "lasa.yaml"


def main(argv: list[str] | None = None) -> None:
    deploy = yaml.safe_load(PROTOCOL.read_text())["deploy"]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("shape")
    p.add_argument("base_job", type=Path, help="the second-order job folder (holds metrics.json)")
    p.add_argument("reference_job", type=Path, help="the first-order job folder of the same split")
    p.add_argument("--descent-budget", type=_value, default=deploy["descent_budget"])
    p.add_argument("--energy-cap", type=_value, default=deploy["energy_cap"])
    p.add_argument("--speed-scale", type=_value, default=deploy["speed_scale"])
    p.add_argument("--directional", type=float, default=deploy["directional"])
    args = p.parse_args(argv)

    from geods_cli.tables.deploy import _measure

    for job in (args.base_job, args.reference_job):
        if not (job / "metrics.json").is_file():
            raise SystemExit(f"error: {job} has no metrics.json; pass a job folder under runs/tables/jobs/lasa/{args.shape}/")
    base, reference = (json.loads((job / "metrics.json").read_text()) for job in (args.base_job, args.reference_job))
    if base.get("status") != "done" or reference.get("status") != "done":
        raise SystemExit(f"error: both jobs must be finished; rerun the sweep for {args.shape} first")
    folder = Path("runs/probes") / f"{args.shape}-{time.strftime('%Y-%m-%d_%H-%M-%S')}"
    if folder.exists():
        raise SystemExit(f"error: {folder} exists; wait a second and rerun")
    record = _measure(base, reference, directional=args.directional, in_metric=deploy["in_metric"], norm=deploy["norm"],
                      label=deploy["label"], energy_cap=args.energy_cap, speed_scale=args.speed_scale,
                      gate_at_rest=deploy["gate_at_rest"], gate_mode=deploy["gate_mode"],
                      eval_substeps=deploy["eval_substeps"], grid_from=None, energy_floor=deploy["energy_floor"],
                      descent_budget=args.descent_budget, folder=folder)
    shown = {k: v for k, v in record.items()
             if k.startswith(("stability_", "dtwd_paper_code", "rmse_paper_code", "directional"))}
    print(json.dumps(shown, indent=1, default=str))
    print(f"written to {folder}")


if __name__ == "__main__":
    main()
