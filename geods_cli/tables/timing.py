"""Seconds per training epoch of several methods, measured side by side in one process, and a
description of the machine (for the training table).

Timings of separate runs depend on what else the machine was doing at the time; ratios are only
meaningful when measured together. :func:`side_by_side` builds every method on the same data and
times ``steps`` full-batch steps of each in turn, for ``rounds`` rounds (so a load spike hits
all methods alike), and reports the median per-step time of each method.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch

from geods_cli.config import TrainConfig
from geods_cli.runs import cpu_info, memory_total
from geods_cli.training import DTYPES, TrainData, loss_fn, make_optimizer

__all__ = ["describe_machine", "side_by_side", "time_steps"]


#: The SIMD extensions that decide which CPU kernels torch and MKL run (``machine.json``'s ``cpu_simd``).
SIMD_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile")


def describe_machine(n_jobs: int | None = None, threads_per_job: int | None = None) -> dict:
    """CPU model, cores, memory, OS, Python/torch versions and the current load average.

    Also what makes trainings differ between machines with the same code and seeds: the CPU's
    vendor, family, model and stepping (a VM's model name often hides its generation), its SIMD
    extensions and the kernel set torch picked (``torch.backends.cpu.get_cpu_capability()``).
    Floating-point results of the same job are identical on one machine and differ in the last
    bits between kernel sets, which 5000 Adam epochs can amplify (docs/findings.md §4).
    """
    info = cpu_info()
    cpu = info.get("model name") or platform.processor() or platform.machine()
    flags = set(info.get("flags", "").split())
    arch = ", ".join(f"{k} {info[k]}" for k in ("vendor_id", "cpu family", "model", "stepping") if k in info)
    try:
        capability = torch.backends.cpu.get_cpu_capability()
    except (AttributeError, RuntimeError):
        capability = ""
    mem = memory_total()
    try:
        load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        load = ""
    return {
        "cpu": cpu, "cpu_id": arch, "cpu_simd": " ".join(f for f in SIMD_FLAGS if f in flags),
        "torch_cpu_capability": capability, "cores": os.cpu_count(), "memory": mem,
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(), "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
        "n_jobs": n_jobs, "threads_per_job": threads_per_job, "load_average": load, "host": platform.node(),
    }


def _data(cfg: TrainConfig, order: int):
    from geods_cli.data import preprocess, resolve_dataset, split, stack

    ds = resolve_dataset(cfg.dataset, Path(cfg.data.root))
    ds = preprocess(ds, cfg.data.n_points)
    train, _ = split(ds, cfg.split_seed, cfg.data.n_train, cfg.data.split_index)
    x, v, a = stack(train)
    t = lambda z: None if z is None else torch.as_tensor(z, dtype=torch.float64)  # noqa: E731
    return TrainData(t(x), t(v), t(a) if order == 2 else None), train


def time_steps(model, data: TrainData, settings, steps: int, opt=None) -> float:
    """Seconds per full-batch step (forward, backward, Adam) over ``steps`` steps."""
    if opt is None:
        opt, _ = make_optimizer(model, settings)
    t0 = time.perf_counter()
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(model, data, settings.loss)
        loss.backward()
        if settings.grad_clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), settings.grad_clip)
        opt.step()
    return (time.perf_counter() - t0) / max(steps, 1)


def side_by_side(configs: Mapping[str, TrainConfig], *, steps: int = 10, rounds: int = 5, warmup: int = 3,
                 threads: int = 1) -> dict[str, dict]:
    """Median seconds per epoch of each configured method, measured interleaved in this process.

    Parameters
    ----------
    configs : method label -> resolved train config (same dataset for a fair ratio).
    steps, rounds, warmup : timed steps per round, rounds, untimed steps first.
    threads : torch threads during the measurement (restored afterwards).

    Returns
    -------
    dict
        method -> ``{"seconds_per_epoch", "min", "max", "rounds", "steps", "n_points"}``.
    """
    from geods_cli.models import build_model

    old = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        built = {}
        for label, cfg in configs.items():
            settings = replace(cfg.train, threads=None)
            torch.manual_seed(cfg.seed)
            dtype = DTYPES[settings.dtype]
            data, train = _data(cfg, 2 if cfg.model.kind == "second_order" else 1)
            model = build_model(cfg.model, train.dim, train.attractor).to(dtype)
            data = data.to(dtype)
            opt, _ = make_optimizer(model, settings)
            model.train()
            time_steps(model, data, settings, warmup, opt)
            built[label] = (model, data, settings, opt)
        samples: dict[str, list[float]] = {k: [] for k in built}
        for _ in range(rounds):
            for label, (model, data, settings, opt) in built.items():
                samples[label].append(time_steps(model, data, settings, steps, opt))
    finally:
        torch.set_num_threads(old)
    return {
        k: {"seconds_per_epoch": float(np.median(v)), "min": float(np.min(v)), "max": float(np.max(v)),
            "rounds": int(rounds), "steps": int(steps), "n_points": int(built[k][1].x.shape[0])}
        for k, v in samples.items()
    }


def ratios(timing: Mapping[str, Mapping], reference: str = "euclideanizing_flow",
           others: Sequence[str] = ("first_order", "second_order")) -> dict[str, float | None]:
    """``reference`` seconds/epoch divided by each other method's."""
    ref = timing.get(reference, {}).get("seconds_per_epoch")
    return {m: (ref / timing[m]["seconds_per_epoch"] if ref and m in timing and timing[m]["seconds_per_epoch"] else None)
            for m in others}
