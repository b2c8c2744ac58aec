"""LASA rows: one per shape, trained in scaled units; job records converted back to mm.

LASA positions are in mm (extent ≈ 50 mm for every shape, speeds up to ≈ 70 mm/s). The models
are not scale invariant in practice: ψ's tanh layers (PyTorch default initialisation) saturate on
inputs of tens of units, the EF's random Fourier features have a fixed lengthscale (1.5), and
Adam's step (lr 1e-2) is absolute in parameter space. The benchmark therefore trains in scaled
units, ``x_train = length_scale × x_mm`` (default 0.1: centimetres, an extent of ≈ 5 like the
arm's joint-space demonstrations in radians), with velocities and accelerations scaled alike and
time unchanged, so every trained DS is a DS in mm after the change of units. Metrics are
converted back (DTWD and RMSE ÷ length_scale, MSEs ÷ length_scale², CS is scale free) and
reported in mm.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from geods_cli.errors import DataError
from geods_cli.tables.records import JobRecord
from geods_cli.tables.schema import ExperimentConfig

__all__ = ["scaled_folder", "ensure_scaled", "lasa_experiment", "to_mm"]

_LINEAR = ("rmse_paper_code", "rmse_paper_text", "dtwd_paper_code", "dtwd_paper_text", "final_distance",
           "stability_threshold", "stability_max_final_distance")
_QUADRATIC = ("final_loss", "first_loss", "test_mse")


def scaled_folder(shape: str, data_root: Path, length_scale: float) -> Path:
    """``<data_root>/lasa_x<length_scale>/<Shape>``."""
    return Path(data_root) / f"lasa_x{length_scale:g}" / shape


def ensure_scaled(shape: str, data_root: Path, length_scale: float) -> Path:
    """Write (once) the dataset folder of ``lasa/<shape>`` in units of ``length_scale`` × mm."""
    from geods_cli.data import lasa_dataset, save_dataset
    from geods_cli.data import Dataset, load_dataset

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


def to_mm(record: JobRecord) -> JobRecord:
    """A job record with lengths converted back from training units to mm (its ``length_scale`` info)."""
    k = record.info.get("length_scale")
    if not k:
        return record

    def linear(group: dict) -> dict:
        out = dict(group)
        for key in (key for key in _LINEAR if out.get(key) is not None):
            for name in (key, f"{key}_std"):
                if out.get(name) is not None:
                    out[name] = float(out[name]) / k
        return out

    quadratic = {key: float(getattr(record, key)) / k**2 for key in _QUADRATIC if getattr(record, key) is not None}
    return replace(record, metrics=linear(record.metrics), stability=linear(record.stability), **quadratic)
