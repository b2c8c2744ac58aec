"""``geods export``: a trained run as one self-contained policy file that a controller loads.

``geods export run=<train run> format=onnx|torchscript`` writes a run directory holding

- ``policy.onnx`` (ONNX, opset of the installed exporter) or ``policy.pt`` (TorchScript);
- ``policy.json``: the order, the dimension, the units, the attractor, the input and output names,
  shapes and dtypes, the geods version, the source run and the check below;
- ``config.yaml``, ``provenance.json``, ``metrics.json`` as every run.

The file computes in float32 the system as it is meant to run, its deployed form
(:func:`geods_cli.deployment.deploy` under the ``deploy`` group, ``conf/deploy/``): a first order
with its speed floor (the trained paths, never slower than ρ|K(x − x*)|, so no start crawls where
∇ψ is steep), a second order steered toward its first-order model by directional dissipation. A
second order with no first-order model (no ``init_from``, no warm start, no ``deploy.reference``)
is exported as trained, which one log line and ``policy.json``'s ``deployed`` say; so does the
Euclideanizing Flow, which has no deployed form. ``deploy=none`` exports the trained field of
:meth:`geods_cli.runs.LoadedRun.field` unchanged.
Order 1 maps ``x`` (B, d) to the velocity ẋ (B, d); order 2 maps ``(x, v)`` (B, d) each to the
acceleration ẍ (B, d). B is free: one state is B = 1.

Before anything is written, the file is loaded back by the runtime a controller would use
(onnxruntime for ONNX, ``torch.jit.load`` for TorchScript) and compared with the torch model in
float32 on ``check.states`` states, in three regions: the data box (the bounding box of the train
and test positions, and of their velocities for order 2), the same box enlarged ``check.far``
times about its centre, and a small ball around the attractor (x* itself included, at rest). The
error of a region is ``max_i |y_i − y_ref_i|∞ / max_i |y_ref_i|∞`` (the largest deviation relative
to the largest field value in that region); an export whose error exceeds ``check.tolerance`` in
any region is refused with one line, and no run directory is left behind. A sample of single
states is also checked one at a time (B = 1).
"""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, Optional

import numpy as np
import torch

from annotated_types import Ge

from geods_cli import __version__, runs
from geods_cli.config import DeploySpec, NonNegativeInt, Positive
from geods_cli.errors import RunError

__all__ = ["CheckSettings", "ExportConfig", "FORMATS", "PolicyModule", "export_policy", "load_policy", "write_policy_file",
           "run_export", "single_state_latency"]

FORMATS = ("onnx", "torchscript")
FILES = {"onnx": "policy.onnx", "torchscript": "policy.pt"}
POLICY_JSON = "policy.json"


@dataclass
class CheckSettings:
    states: Annotated[int, Ge(3)] = 10_000  # states compared: 40 % in the box, 40 % far, 20 % at the attractor
    far: Annotated[float, Ge(1)] = 10.0     # the far region: the data box enlarged this many times about its centre
    tolerance: Positive = 1e-5    # largest relative error (float32) accepted in any region
    single: NonNegativeInt = 50   # states also checked one at a time (B = 1)
    seed: NonNegativeInt = 0


@dataclass
class ExportConfig:
    run: str = "???"              # the train run directory to export
    format: Literal["onnx", "torchscript"] = "onnx"
    deploy: DeploySpec = field(default_factory=DeploySpec)  # the deployed form (conf/deploy/; deploy=none: as trained)
    check: CheckSettings = field(default_factory=CheckSettings)
    latency_calls: NonNegativeInt = 2000  # single-state calls timed for metrics.json (0: no timing)
    run_dir: Optional[str] = None
    name: str = ""


class PolicyModule(torch.nn.Module):
    """The exported computation: the system's field in float32, ``x`` → ẋ or ``(x, v)`` → ẍ."""

    def __init__(self, system: torch.nn.Module):
        super().__init__()
        self.system = copy.deepcopy(system).to(torch.float32).eval()
        for p in self.system.parameters():
            p.requires_grad_(False)
        self.order = int(system.order)

    def forward(self, x: torch.Tensor, v: Optional[torch.Tensor] = None) -> torch.Tensor:
        return self.system(x) if self.order == 1 else self.system(x, v)


def _io(order: int, dim: int, units: str) -> tuple[list[dict], list[dict]]:
    u = units or "unit"
    inputs = [{"name": "x", "shape": ["batch", dim], "dtype": "float32", "units": u}]
    if order == 2:
        inputs.append({"name": "v", "shape": ["batch", dim], "dtype": "float32", "units": f"{u}/s"})
        outputs = [{"name": "acceleration", "shape": ["batch", dim], "dtype": "float32", "units": f"{u}/s^2"}]
    else:
        outputs = [{"name": "velocity", "shape": ["batch", dim], "dtype": "float32", "units": f"{u}/s"}]
    return inputs, outputs


# --------------------------------------------------------------------------- writing and loading


def write_policy_file(module: PolicyModule, fmt: str, path: Path, names: list[str], out_name: str) -> None:
    dim = module.system.dim
    example = tuple(torch.zeros(3, dim) for _ in names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if fmt == "onnx":
            import logging

            batch = torch.export.Dim("batch", min=1)
            quiet = logging.getLogger("torch.onnx")
            level, quiet.level = quiet.level, logging.ERROR
            try:
                torch.onnx.export(module, example, str(path), input_names=names, output_names=[out_name],
                                  dynamic_shapes=tuple({0: batch} for _ in names), dynamo=True,
                                  external_data=False, verbose=False)
            finally:
                quiet.setLevel(level)
        else:
            traced = torch.jit.trace(module, example, check_trace=False)
            torch.jit.save(traced, str(path))


def load_policy(path: str | Path):
    """A callable ``f(x[, v]) -> y`` (numpy float32 in and out) over an exported policy file."""
    path = Path(path)
    if path.suffix == ".onnx":
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        runtime = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        names = [i.name for i in runtime.get_inputs()]

        def onnx_policy(*arrays: np.ndarray) -> np.ndarray:
            return runtime.run(None, {n: np.ascontiguousarray(a, dtype=np.float32) for n, a in zip(names, arrays)})[0]

        return onnx_policy
    module = torch.jit.load(str(path), map_location="cpu")

    def torchscript_policy(*arrays: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(*(torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)) for a in arrays)).numpy()

    return torchscript_policy


# --------------------------------------------------------------------------- the check


def check_states(loaded, n: int, far: float, seed: int) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """States of the three regions: ``{"box"|"far"|"attractor": (x, v or None)}``, float32."""
    rng = np.random.default_rng(seed)
    order = int(loaded.model.order)
    pos = np.concatenate([t[:, : loaded.model.dim] for t in (*_positions(loaded.train), *_positions(loaded.test))])
    lo, hi = pos.min(0), pos.max(0)
    vel = np.concatenate([*_velocities(loaded.train), *_velocities(loaded.test)]) if order == 2 else None
    vlo, vhi = (vel.min(0), vel.max(0)) if vel is not None else (None, None)
    n_box, n_far = int(0.4 * n), int(0.4 * n)
    n_att = max(n - n_box - n_far, 1)

    def uniform(a, b, k, scale=1.0):
        c, h = (a + b) / 2, (b - a) / 2 * scale
        return (c + h * rng.uniform(-1, 1, (k, len(a)))).astype(np.float32)

    x_star = loaded.model.attractor.detach().numpy()
    ball = 1e-3 * np.maximum(hi - lo, 1e-6)
    att = (x_star + ball * rng.uniform(-1, 1, (n_att, len(x_star)))).astype(np.float32)
    att[0] = x_star
    out = {"box": (uniform(lo, hi, n_box), uniform(vlo, vhi, n_box) if order == 2 else None),
           "far": (uniform(lo, hi, n_far, far), uniform(vlo, vhi, n_far, far) if order == 2 else None)}
    if order == 2:
        vball = 1e-3 * np.maximum(vhi - vlo, 1e-6)
        va = (vball * rng.uniform(-1, 1, (n_att, len(x_star)))).astype(np.float32)
        va[0] = 0.0
        out["attractor"] = (att, va)
    else:
        out["attractor"] = (att, None)
    return out


def _positions(ds) -> list[np.ndarray]:
    return [np.asarray(t.x) for t in ds.trajectories]


def _velocities(ds) -> list[np.ndarray]:
    return [np.asarray(t.v) for t in ds.trajectories if t.v is not None]


def _relative_error(y: np.ndarray, ref: np.ndarray) -> float:
    if not np.all(np.isfinite(y)):
        return float("inf")
    scale = float(np.abs(ref).max()) or 1.0
    return float(np.abs(y - ref).max() / scale)


def check_policy(policy, module: PolicyModule, states: dict, single: int) -> dict[str, float]:
    """The relative error of ``policy`` against ``module`` in each region, and over ``single`` states
    given one at a time (key ``single_state``)."""
    errors, first = {}, []
    for region, (x, v) in states.items():
        args = (x,) if v is None else (x, v)
        with torch.no_grad():
            ref = module(*(torch.from_numpy(a) for a in args)).numpy()
        errors[region] = _relative_error(policy(*args), ref)
        first.append((args, ref))
    worst = 0.0
    args, ref = first[0]
    scale = float(np.abs(ref).max()) or 1.0
    for i in range(min(single, len(ref))):
        y = policy(*(a[i:i + 1] for a in args))
        worst = max(worst, float(np.abs(y - ref[i:i + 1]).max()) / scale if np.all(np.isfinite(y)) else float("inf"))
    errors["single_state"] = worst
    return errors


def single_state_latency(policy, dim: int, order: int, calls: int = 2000, seed: int = 0) -> dict[str, float]:
    """p50 and p99 of one single-state call of ``policy``, in µs (after 50 warm-up calls)."""
    rng = np.random.default_rng(seed)
    xs = rng.standard_normal((calls + 50, 1, dim)).astype(np.float32)
    times = np.empty(calls)
    for i in range(calls + 50):
        args = (xs[i],) if order == 1 else (xs[i], xs[-1 - i])
        t0 = time.perf_counter()
        policy(*args)
        if i >= 50:
            times[i - 50] = time.perf_counter() - t0
    return {"p50_us": float(np.percentile(times, 50) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6)}


# --------------------------------------------------------------------------- the task


def export_policy(loaded, fmt: str, folder: Path, check: CheckSettings, spec: DeploySpec = DeploySpec()) -> dict:
    """Write the policy file of ``loaded``'s deployed form under ``spec`` into ``folder`` and check it;
    returns the policy.json dict.

    Raises :class:`RunError` (one line) if the exporter fails or the check exceeds its tolerance, and
    :class:`~geods_cli.errors.ConfigError` for a deploy setting the run cannot take.
    """
    from geods_cli.deployment import deploy

    if loaded.model.order not in (1, 2):
        raise RunError(f"run {loaded.path} holds no first- or second-order system; nothing to export")
    deployed = deploy(loaded, spec)
    system = deployed.system
    if not deployed.deployed and spec.form != "none":
        runs.log.warning("export: run %s is exported as trained: %s", loaded.path, deployed.form)
    module = PolicyModule(system)
    inputs, outputs = _io(module.order, system.dim, loaded.train.units)
    path = folder / FILES[fmt]
    try:
        write_policy_file(module, fmt, path, [i["name"] for i in inputs], outputs[0]["name"])
    except Exception as err:  # noqa: BLE001 - any exporter failure becomes the one-line refusal
        msg = str(err).strip().splitlines()[0][:160] if str(err).strip() else type(err).__name__
        raise RunError(f"the {fmt} exporter failed on {loaded.path} ({type(err).__name__}: {msg}); "
                       f"try format={'torchscript' if fmt == 'onnx' else 'onnx'}") from None
    states = check_states(loaded, check.states, check.far, check.seed)
    errors = check_policy(load_policy(path), module, states, check.single)
    bad = {k: v for k, v in errors.items() if not v <= check.tolerance}
    if bad:
        worst = max(bad, key=bad.get)
        raise RunError(f"the exported {fmt} file differs from the torch model by {bad[worst]:.3g} (relative, region "
                       f"'{worst}') > check.tolerance={check.tolerance:g}; not written")
    return {
        "format": fmt, "file": path.name, "order": module.order, "dim": int(system.dim),
        "units": loaded.train.units, "attractor": [float(a) for a in system.attractor.detach().numpy()],
        "inputs": inputs, "outputs": outputs, "dtype": "float32",
        "model": loaded.config.model.kind, "deployed": deployed.form, "dataset": loaded.config.dataset,
        "geods_version": __version__, "source_run": str(Path(loaded.path).resolve()),
        "check": {"states": int(sum(len(x) for x, _ in states.values())), "tolerance": check.tolerance,
                  "relative_error": errors, "far": check.far},
    }


def run_export(cfg: ExportConfig) -> Path:
    """``geods export``: build and check the file in a scratch folder, then write the run directory."""
    from geods_cli.config import to_dict

    loaded = runs.load_run(cfg.run)
    with tempfile.TemporaryDirectory(prefix="geods-export-") as scratch:
        policy = export_policy(loaded, cfg.format, Path(scratch), cfg.check, cfg.deploy)
        tag = Path(cfg.run).name + f"_{cfg.format}" + (f"_{cfg.name}" if cfg.name else "")
        run_dir = runs.start_run("export", to_dict(cfg), cfg.run_dir, tag, loaded.config.seed)
        shutil.move(str(Path(scratch) / policy["file"]), run_dir / policy["file"])
    (run_dir / POLICY_JSON).write_text(json.dumps(policy, indent=2) + "\n")
    metrics = {"format": cfg.format, "order": policy["order"], "dim": policy["dim"], "deployed": policy["deployed"],
               **{f"error_{k}": v for k, v in policy["check"]["relative_error"].items()}}
    if cfg.latency_calls:
        lat = single_state_latency(load_policy(run_dir / policy["file"]), policy["dim"], policy["order"],
                                   cfg.latency_calls)
        metrics.update({f"latency_{k}": v for k, v in lat.items()})
    runs.write_metrics(run_dir, metrics)
    runs.log.info("exported %s: %s", cfg.format, json.dumps(metrics))
    return run_dir
