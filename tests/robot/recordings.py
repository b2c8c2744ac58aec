"""Synthetic user recordings for the robot tests: the shipped Franka demonstrations moved to other
places in the workspace, written as a plain folder of CSV files (no dataset.yaml), as a user's own
kinesthetic recordings would be."""

from __future__ import annotations

import csv
from pathlib import Path

SHIFTS = {
    "shipped": (0.0, 0.0, 0.0),
    "reach": (0.01, -0.01, 0.0),   # x* 1.4 cm farther out, close to the reach with the tool down
    "high": (0.0, 0.0, 0.1),       # the paths rise to 0.55 m: at the reach with the tool down
    "low": (0.0, 0.0, -0.07),      # x* 3 cm above the floor plane
    "out_of_reach": (0.3, 0.0, 0.0),
}
"""Name → shift (m, robot frame) of every recorded position."""


def shifted_recordings(folder: Path, shift=(0.0, 0.0, 0.0), demos=None) -> Path:
    """Write the shipped demonstrations (``demo_<k>.csv`` for k in ``demos``, default all) into
    ``folder`` with every position moved by ``shift``; velocities and accelerations unchanged."""
    from geods_cli.data.franka import shipped_franka_folder

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for src in sorted(shipped_franka_folder().glob("demo_*.csv")):
        if demos is not None and int(src.stem.split("_")[1]) not in demos:
            continue
        with open(src, newline="") as fh:
            rows = list(csv.reader(fh))
        header, body = rows[0], rows[1:]
        cols = [header.index(f"x{i + 1}") for i in range(3)]
        for row in body:
            for c, s in zip(cols, shift):
                row[c] = f"{float(row[c]) + s:.6f}"
        with open(folder / src.name, "w", newline="") as fh:
            csv.writer(fh).writerows([header, *body])
    return folder
