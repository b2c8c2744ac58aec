"""A simulation as files: what :func:`geods_cli.robot.simulate.simulate` returned, in a folder."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from geods_cli.robot.simulate import Simulation

__all__ = ["write_simulation"]


def write_simulation(out_dir: Path, sim: Simulation) -> None:
    """Write ``sim`` into ``out_dir``: ``metrics.json`` (``sim.metrics``), ``episodes.csv`` (one row
    per demo), ``paths.npz`` (per demo, at ``record_hz``: ``<name>/t, p, q, dq, tau, phase,
    reference`` and, with a push, ``<name>/nominal_p``), ``simulate_settings.json`` and, with
    ``settings.figures``, ``figures/paths3d``, ``figures/joints``, ``figures/tick_hist`` (.png and
    .pdf)."""
    out_dir = Path(out_dir)
    episodes, nominals, per = sim.episodes, sim.nominals, sim.per_episode
    metrics, settings, model = sim.metrics, sim.settings, sim.model
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n",
                                          encoding="utf-8")
    keys = sorted({k for d in per for k in d})
    with open(out_dir / "episodes.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["demo"] + keys)
        for ep, d in zip(episodes, per):
            w.writerow([ep.name] + [d.get(k, "") for k in keys])
    stride = max(1, int(round(1.0 / (settings.record_hz * settings.world.time_step))))
    arrays: dict[str, np.ndarray] = {}
    for ep, nom in zip(episodes, nominals):
        for key in ("t", "p", "q", "dq", "tau", "phase"):
            arrays[f"{ep.name}/{key}"] = getattr(ep, key)[::stride]
        arrays[f"{ep.name}/reference"] = ep.reference
        if nom is not None:
            arrays[f"{ep.name}/nominal_p"] = nom.p[::stride]
    np.savez_compressed(out_dir / "paths.npz", **arrays)
    (out_dir / "simulate_settings.json").write_text(
        json.dumps(asdict(settings), indent=2, default=str) + "\n", encoding="utf-8")
    if settings.figures:
        from geods_cli.robot.figures import write_figures

        write_figures(out_dir / "figures", episodes, nominals, metrics, settings, model)
