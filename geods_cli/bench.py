"""``make bench``: measured speeds, closed form against the generic autodiff oracle, in one run.

Prints, for a ψ = 2×64 tanh MLP on 3800 points (the paper's training-set size) in float32:
milliseconds per full-batch training step (forward + backward + Adam) of the first- and second-order
losses through the closed forms of :mod:`geods_cli.geometry.closed_form`, the same compiled
(``train.compile``), and through :mod:`geods_cli.geometry.oracle` (G = JᵀJ by autodiff, Γ by the
Koszul formula: the generic computation), and their ratios (timed alternately); seconds per epoch
and whole ``geods train`` runs of EF (eager and with ``train.compile``), first and second order and
the first order in learned coordinates (``model=latent_first_order``) on arm2_demo1, and, first,
where EF's epoch goes (:func:`bench_ef_epoch`: the parts of the bare step with glibc's default
allocator and with the memory kept, then ``fit``'s epoch eager and compiled, each against the
default bare step); the field-evaluation and rollout throughput, the single-state query latencies
and (when the robot stack is installed) the per-tick control breakdown. Timings are medians over
repeated runs.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
import torch

from geods_cli.dynamics import FirstOrderDS, SecondOrderDS, SPDMatrix, rollout
from geods_cli.geometry import PsiMLP, oracle


class OracleFirst(torch.nn.Module):
    order = 1

    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, x):
        return oracle.first_order_field(self.m.embedding, self.m.stiffness(), x, self.m.attractor)


class OracleSecond(torch.nn.Module):
    order = 2

    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, x, v):
        m = self.m
        return oracle.second_order_field(m.embedding, m.stiffness(), m.damping(), x, v, m.attractor)


def _interleaved_ms(a, b, repeats: int, warmup: int = 2) -> tuple[float, float]:
    """Medians of ``a`` and ``b`` timed alternately, so load changes hit both alike."""
    for _ in range(warmup):
        a(), b()
    ta, tb = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        a()
        ta.append(time.perf_counter() - t)
        t = time.perf_counter()
        b()
        tb.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ta), 1e3 * statistics.median(tb)


def _train_step(model, x, v, a, compile: bool = False):
    """One full-batch step (forward, backward, Adam) of ``model``, the loss and backward through
    :func:`geods_cli.training.loss_and_backward` (eager, or compiled as ``train.compile`` does)."""
    from geods_cli.training import TrainData, loss_and_backward

    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)  # as training.make_optimizer
    loss_backward = loss_and_backward(model, TrainData(x, v, a), "mse", compile)

    def step():
        opt.zero_grad(set_to_none=True)
        loss_backward()
        opt.step()

    return step


def bench_training(n: int = 3800, hidden=(64, 64), repeats: int = 20, compiled: bool = True) -> list[tuple]:
    """(name, closed form ms, oracle ms, compiled closed form ms or None, compile seconds) per order."""
    g = torch.Generator().manual_seed(0)
    x, v, a = (torch.randn(n, 2, generator=g) for _ in range(3))
    rows = []
    for order in (1, 2):
        torch.manual_seed(0)
        psi = PsiMLP(2, hidden)
        m = FirstOrderDS(psi, SPDMatrix(2)) if order == 1 else SecondOrderDS(psi, SPDMatrix(2), SPDMatrix(2))
        oracle_model = OracleFirst(m) if order == 1 else OracleSecond(m)
        fast, compile_s = None, None
        if compiled:
            step = _train_step(m, x, v, a, compile=True)
            t = time.perf_counter()
            step()  # compiles (or loads the disk cache)
            compile_s = time.perf_counter() - t
            eager = _train_step(m, x, v, a)
            closed, fast = _interleaved_ms(eager, step, repeats)
            orac, _ = _interleaved_ms(_train_step(oracle_model, x, v, a), eager, repeats)
        else:
            closed, orac = _interleaved_ms(_train_step(m, x, v, a), _train_step(oracle_model, x, v, a), repeats)
        rows.append((f"train step, order {order}", closed, orac, fast, compile_s))
    return rows


def bench_whole_trainings(threads: int = 2) -> dict[str, dict]:
    """Wall seconds of whole ``geods train`` runs on arm2_demo1 with ``train=fast`` (the stall rule): first
    order, second order started from it (``init_from``), the latent first order, EF and EF with
    ``train.compile=true`` (its compile, or its load from the disk cache, included), each as the command
    runs it (data, training, checkpoint, run directory) in a scratch folder; epochs, stop reason and final
    loss beside."""
    import json
    import tempfile
    from pathlib import Path

    from geods_cli.data import generate_dataset
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tasks import run_train

    out = {}
    with tempfile.TemporaryDirectory() as root:
        generate_dataset("arm2_demo1", Path(root))
        first = None
        for label in ("first_order", "second_order", "latent_first_order", "euclideanizing_flow",
                      "euclideanizing_flow, train.compile"):
            model = label.split(",")[0]
            ov = [f"model={model}", "train=fast", f"train.threads={threads}", f"data.root={root}",
                  f"run_dir={root}/{label.replace(', ', '_').replace('.', '_')}"]
            if model == "second_order":
                ov.append(f"init_from={first}")
            if label.endswith("train.compile"):
                ov.append("train.compile=true")
            t = time.perf_counter()
            run = run_train(compose_train(ov, f"bench, {model}"), progress=False)
            seconds = time.perf_counter() - t
            metrics = json.loads((Path(run) / "metrics.json").read_text())
            out[label] = {"seconds": seconds, "epochs": metrics.get("epochs"), "stop_reason": metrics.get("stop_reason"),
                          "final_loss": metrics.get("final_loss")}
            if model == "first_order":
                first = run
    return out


def bench_field(n: int = 3800, hidden=(64, 64), repeats: int = 20) -> list[tuple]:
    g = torch.Generator().manual_seed(1)
    x, v = torch.randn(n, 2, generator=g), torch.randn(n, 2, generator=g)
    torch.manual_seed(0)
    m = SecondOrderDS(PsiMLP(2, hidden), SPDMatrix(2), SPDMatrix(2))
    o = OracleSecond(m)
    with torch.no_grad():
        closed, orac = _interleaved_ms(lambda: m(x, v), lambda: o(x, v), repeats)
    return [("field eval, order 2 (no grad)", closed, orac)]


def bench_rollout(batch: int = 100, steps: int = 2000) -> tuple[float, float]:
    """Seconds of a second-order grid rollout through torch and through the batched numpy path
    (:func:`geods_cli.dynamics.fast.batched`, what the stability check uses)."""
    from geods_cli.dynamics.fast import batched

    torch.manual_seed(0)
    m = SecondOrderDS(PsiMLP(2, (64, 64)), SPDMatrix(2), SPDMatrix(2)).double()
    x0 = torch.randn(batch, 2, dtype=torch.float64)
    out = []
    for system in (m, batched(m)):
        t = time.perf_counter()
        rollout(system, x0, dt=0.01, steps=steps, method="semi_implicit")
        out.append(time.perf_counter() - t)
    return out[0], out[1]


def bench_flow_rollout(batch: int = 100, steps: int = 1000) -> tuple[float, float]:
    """Seconds of a grid rollout of the paper's Euclideanizing Flow (10 layers x 200 features, output
    layers drawn away from the identity) through torch and through :class:`~geods_cli.dynamics.fast.NumpyFlow`."""
    from geods_cli.dynamics.fast import batched
    from geods_cli.dynamics.flows import EuclideanizingFlow

    torch.manual_seed(0)
    m = EuclideanizingFlow(2).double()
    with torch.no_grad():
        for layer in m.layers:
            layer.net.output.weight.normal_(0.0, 0.1)
    x0 = torch.randn(batch, 2, dtype=torch.float64)
    out = []
    for system in (m, batched(m)):
        rollout(system, x0, dt=0.01, steps=200)  # warm-up (allocator, caches)
        t = time.perf_counter()
        rollout(system, x0, dt=0.01, steps=steps)
        out.append(time.perf_counter() - t)
    return out[0], out[1]


def bench_cos(shape=(100, 200), repeats: int = 100, inner: int = 20) -> tuple[float, float]:
    """Nanoseconds per element of float64 cos through torch and through numpy on a (100, 200) array:
    the EF grid check's feature size (100 starts x 200 Fourier features, a cos and a sin per layer
    and step), and the part of its time that differs most between machines."""
    z = torch.randn(*shape, dtype=torch.float64)
    zn = z.numpy()
    batch = lambda fn: lambda: [fn() for _ in range(inner)]  # noqa: E731  (timer noise ≪ one sample)
    ms_torch, ms_numpy = _interleaved_ms(batch(lambda: torch.cos(z)), batch(lambda: np.cos(zn)), repeats, warmup=5)
    per_element = 1e6 / inner / z.numel()  # ms per sample → ns per element
    return ms_torch * per_element, ms_numpy * per_element


def bench_policy(calls: int = 2000) -> list[tuple[str, str, dict]]:
    """Single-state latency (p50, p99 in µs) of a 2×64 ψ policy, order 1 and 2: torch eager, the numpy
    path (:class:`~geods_cli.dynamics.fast.NumpyDS`) and the files of ``geods export`` (ONNX through
    onnxruntime, TorchScript through ``torch.jit.load``), each called with one state at a time."""
    import tempfile
    from pathlib import Path

    from geods_cli.dynamics.fast import NumpyDS
    from geods_cli.export import FILES, PolicyModule, write_policy_file, load_policy, single_state_latency

    rows = []
    for order in (1, 2):
        torch.manual_seed(0)
        psi = PsiMLP(2, (64, 64))
        m = FirstOrderDS(psi, SPDMatrix(2)) if order == 1 else SecondOrderDS(psi, SPDMatrix(2), SPDMatrix(2))
        module = PolicyModule(m)

        def eager(*arrays):
            with torch.no_grad():
                return module(*(torch.from_numpy(a) for a in arrays)).numpy()

        ds = NumpyDS.from_model(m.double())
        numpy_path = (lambda x: ds(x[0])) if order == 1 else (lambda x, v: ds(x[0], v[0]))
        rows.append((f"order {order}", "torch eager", single_state_latency(eager, 2, order, calls)))
        rows.append((f"order {order}", "numpy (NumpyDS)", single_state_latency(numpy_path, 2, order, calls)))
        names = ["x"] if order == 1 else ["x", "v"]
        with tempfile.TemporaryDirectory() as tmp:
            for fmt in ("onnx", "torchscript"):
                path = Path(tmp) / FILES[fmt]
                write_policy_file(module, fmt, path, names, "y")
                rows.append((f"order {order}", f"{fmt} file", single_state_latency(load_policy(path), 2, order, calls)))
    return rows


def bench_epochs(threads: int = 2, steps: int = 5, rounds: int = 3) -> dict[str, dict]:
    """Seconds per training epoch of EF, first and second order and the latent first order on
    arm2_demo1 (the paper's training set, the default configs), measured side by side in this process
    (:func:`geods_cli.tables.timing.side_by_side`); the dataset is generated in a scratch folder."""
    import tempfile
    from pathlib import Path

    from geods_cli.data import generate_dataset
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tables.timing import side_by_side

    with tempfile.TemporaryDirectory() as root:
        generate_dataset("arm2_demo1", Path(root))
        configs = {m: compose_train([f"model={m}", f"data.root={root}"], f"bench, {m}")
                   for m in ("euclideanizing_flow", "first_order", "second_order", "latent_first_order")}
        return side_by_side(configs, steps=steps, rounds=rounds, warmup=2, threads=threads)


def _minor_faults() -> int:
    """Minor page faults of this process so far (pages the kernel mapped in on first touch)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _step_parts(model, data, settings, steps: int, warmup: int = 3) -> dict[str, float]:
    """Median milliseconds of each part of an eager full-batch step, as :func:`geods_cli.training.fit`
    runs it (zero_grad, forward, loss, backward, the loss read as a float, Adam), their sum per step
    (``step``), and the minor page faults per step."""
    from geods_cli.training import LOSSES, make_optimizer

    opt, _ = make_optimizer(model, settings)
    crit = LOSSES[settings.loss]
    names = ("zero_grad", "forward", "loss", "backward", "float(loss)", "adam")
    samples: dict[str, list[float]] = {k: [] for k in names + ("step",)}
    faults = 0
    for i in range(warmup + steps):
        f0, t = _minor_faults(), [time.perf_counter()]
        opt.zero_grad(set_to_none=True)
        t.append(time.perf_counter())
        pred = model(data.x)
        t.append(time.perf_counter())
        loss = crit(pred, data.v)
        t.append(time.perf_counter())
        loss.backward()
        t.append(time.perf_counter())
        float(loss.detach())
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        if i >= warmup:
            faults += _minor_faults() - f0
            for k, a, b in zip(names, t, t[1:]):
                samples[k].append(b - a)
            samples["step"].append(t[-1] - t[0])
    out = {k: 1e3 * statistics.median(v) for k, v in samples.items()}
    out["faults"] = faults / steps
    return out


def _fit_epoch_ms(model, data, settings, epochs: int, skip: int) -> float:
    """Median milliseconds per epoch of :func:`geods_cli.training.fit` itself (its whole loop: the step,
    the divergence and keep_best checks, the scheduler, the history, the stall rule) over ``epochs``
    epochs, from the wall times it records, the first ``skip`` left out (warm-up, compiling)."""
    from dataclasses import replace

    from geods_cli.training import fit

    history = fit(model, data, replace(settings, max_epochs=epochs, checkpoint_every=0, threads=None))
    seconds = np.diff([0.0, *history.seconds])[skip:]
    return 1e3 * float(np.median(seconds))


def bench_ef_epoch(threads: int = 2, steps: int = 10, epochs: int = 30) -> list[tuple[str, float, str]]:
    """Where EF's training epoch goes on arm2_demo1 (the default EF config, float32): rows
    ``(what, ms, note)``.

    First the parts of an eager step with glibc's default allocator thresholds (this must run before
    anything in the process calls :func:`geods_cli.training.keep_freed_memory`, so ``main`` runs it
    first), then the same after it, then epochs of :func:`geods_cli.training.fit` itself, eager and
    with ``train.compile`` (compiled graphs come from the disk cache when there, else the first
    epochs compile and are skipped)."""
    import tempfile
    from dataclasses import replace
    from pathlib import Path

    from geods_cli.data import generate_dataset
    from geods_cli.models import build_model
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tables.timing import _data
    from geods_cli.training import DTYPES, keep_freed_memory

    old = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        with tempfile.TemporaryDirectory() as root:
            generate_dataset("arm2_demo1", Path(root))
            cfg = compose_train(["model=euclideanizing_flow", f"data.root={root}"], "bench, EF epoch")
            data, train = _data(cfg, 1)
        settings = cfg.train
        data = data.to(DTYPES[settings.dtype])

        def model():
            torch.manual_seed(cfg.seed)
            return build_model(cfg.model, train.dim, train.attractor).to(DTYPES[settings.dtype]).train()

        rows = []
        for allocator, parts in (("default allocator", None), ("memory kept", keep_freed_memory)):
            if parts is not None:
                parts()
            p = _step_parts(model(), data, settings, steps)
            rows += [(f"{k} ({allocator})", p[k], "") for k in ("zero_grad", "forward", "loss", "backward", "float(loss)", "adam")]
            rows.append((f"bare step ({allocator})", p["step"], f"{p['faults']:.0f} page faults/step"))
        rows.append(("fit epoch, eager", _fit_epoch_ms(model(), data, settings, epochs, skip=2), ""))
        rows.append(("fit epoch, train.compile", _fit_epoch_ms(model(), data, replace(settings, compile=True), epochs + 5, skip=5), ""))
    finally:
        torch.set_num_threads(old)
    return rows


def bench_grid_check(shape: str = "lasa/Angle", threads: int = 1) -> list[tuple[str, float, float, int, int]]:
    """Seconds of the grid stability check (10 x 10 starts, 300 s, the evaluation's dt 0.01) of one
    LASA shape, trained here (``train=fast``, seed 0): the fixed-step rollout of every start to the
    horizon (``method="fixed", early_exit=False``, the check as it was) and the default check
    (adaptive steps, arrived starts out of the batch), for the first order, its deployed form (speed
    floor) and the deployed second order (directional dissipation); with both failure counts."""
    import tempfile
    from pathlib import Path

    from geods_cli import runs
    from geods_cli.config import DeploySpec
    from geods_cli.deployment import deploy
    from geods_cli.stability import stability_check
    from geods_cli.tables.experiment import compose_train
    from geods_cli.tasks import run_train

    out = []
    with tempfile.TemporaryDirectory() as root:
        loaded = {}
        for model in ("first_order", "second_order"):
            cfg = compose_train([f"dataset={shape}", f"model={model}", "train=fast", f"train.threads={threads}",
                                 "seed=0", f"run_dir={Path(root) / model}"], f"bench, {model}")
            loaded[model] = runs.load_run(run_train(cfg, progress=False))
        systems = [("first order", loaded["first_order"], loaded["first_order"].model),
                   ("first order, deployed", loaded["first_order"], deploy(loaded["first_order"], DeploySpec()).system),
                   ("second order, deployed", loaded["second_order"], deploy(loaded["second_order"], DeploySpec()).system)]
        for name, run, system in systems:
            pts = np.concatenate([t.x for t in (*run.train.trajectories, *run.test.trajectories)])
            kw = dict(grid=10, margin=0.3, tol=0.01, horizon=300.0, dt=0.01)
            t = time.perf_counter()
            old = stability_check(system, pts, method="fixed", early_exit=False, **kw)
            t_old = time.perf_counter() - t
            t = time.perf_counter()
            new = stability_check(system, pts, **kw)
            t_new = time.perf_counter() - t
            out.append((name, t_old, t_new, old.n_failed, new.n_failed))
    return out


def _write_csv(rows: list[tuple], path) -> None:
    import csv
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["section", "what", "path", "value", "unit"])
        w.writerows(rows)


def main(argv=None) -> None:
    from datetime import datetime

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    p.add_argument("--no-robot", action="store_true", help="skip the robot control-tick breakdown")
    p.add_argument("--no-export", action="store_true", help="skip the exported-policy latencies")
    p.add_argument("--no-compile", action="store_true", help="skip the compiled training step")
    p.add_argument("--no-whole", action="store_true", help="skip the whole trainings (EF takes minutes)")
    p.add_argument("--no-grid-check", action="store_true", help="skip the grid stability check (trains a LASA shape)")
    p.add_argument("--csv", default=None, help="where the numbers go as CSV (default runs/bench/<timestamp>.csv)")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    rows: list[tuple] = []  # (section, what, path, value, unit): everything printed, for the CSV
    # first: its baseline needs glibc's default allocator thresholds, which training changes for the process
    ef = bench_ef_epoch(threads=torch.get_num_threads())
    print(f"geods bench — {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, float32, psi 2x64 tanh, 3800 points")
    print(f"{'what':38s} {'closed form ms':>15s} {'autodiff oracle ms':>19s} {'ratio':>7s} {'compiled ms':>12s} "
          f"{'oracle/compiled':>16s} {'compile s':>10s}")
    for name, c, o, fast, compile_s in bench_training(repeats=args.repeats, compiled=not args.no_compile):
        more = "" if fast is None else f" {fast:12.2f} {o / fast:15.1f}x {compile_s:10.1f}"
        print(f"{name:38s} {c:15.2f} {o:19.2f} {o / c:6.1f}x{more}")
        rows += [("step", name, "closed form", c, "ms"), ("step", name, "autodiff oracle", o, "ms")]
        if fast is not None:
            rows += [("step", name, "closed form, compiled", fast, "ms"), ("step", name, "compile", compile_s, "s")]
    for name, c, o in bench_field(repeats=args.repeats):
        print(f"{name:38s} {c:15.2f} {o:19.2f} {o / c:6.1f}x")
        rows += [("step", name, "closed form", c, "ms"), ("step", name, "autodiff oracle", o, "ms")]
    base = ef[[w for w, _, _ in ef].index("bare step (default allocator)")][1]
    print(f"{'EF epoch, arm2_demo1 (' + str(torch.get_num_threads()) + ' threads)':38s} {'ms':>15s} {'bare step (default)/this':>25s}")
    for what, ms, note in ef:
        print(f"{what:38s} {ms:15.2f} {base / ms:24.2f}x  {note}")
        rows.append(("EF epoch", what, "arm2_demo1, default EF config", ms, "ms"))
    print(f"{'training epoch, arm2_demo1 (' + str(torch.get_num_threads()) + ' threads)':38s} {'s/epoch':>15s} {'x first order':>19s}")
    epochs = bench_epochs(threads=torch.get_num_threads())
    for m, t in epochs.items():
        print(f"{m:38s} {t['seconds_per_epoch']:15.4f} {t['seconds_per_epoch'] / epochs['first_order']['seconds_per_epoch']:18.2f}x")
        rows.append(("epoch", m, f"arm2_demo1, {t['n_points']} points", t["seconds_per_epoch"], "s"))
    if not args.no_whole:
        print(f"{'whole geods train, arm2_demo1, train=fast':38s} {'wall s':>15s} {'epochs':>19s} {'stop':>10s} {'final loss':>11s}")
        for m, t in bench_whole_trainings(threads=torch.get_num_threads()).items():
            print(f"{m:38s} {t['seconds']:15.1f} {t['epochs']!s:>19s} {t['stop_reason']!s:>10s} {t['final_loss']:11.4g}")
            rows.append(("whole training", m, "arm2_demo1, train=fast", t["seconds"], "s"))
    sec, fast = bench_rollout()
    print(f"rollout order 2, 100 starts x 2000 steps (float64): torch {sec:.2f} s = {1e6 * sec / 2000:.0f} us/step, "
          f"batched numpy {fast:.2f} s = {1e6 * fast / 2000:.0f} us/step, {sec / fast:.1f}x")
    rows += [("rollout", "order 2, 100 starts x 2000 steps", "torch", sec, "s"),
             ("rollout", "order 2, 100 starts x 2000 steps", "batched numpy", fast, "s")]
    sec, fast = bench_flow_rollout()
    print(f"rollout EF (10 x 200), 100 starts x 1000 steps (float64): torch {sec:.2f} s = {1e6 * sec / 1000:.0f} us/step, "
          f"numpy flow {fast:.2f} s = {1e6 * fast / 1000:.0f} us/step, {sec / fast:.1f}x")
    rows += [("rollout", "EF 10x200, 100 starts x 1000 steps", "torch", sec, "s"),
             ("rollout", "EF 10x200, 100 starts x 1000 steps", "numpy flow", fast, "s")]
    c_torch, c_numpy = bench_cos()
    print(f"cos, float64 (100, 200): torch {c_torch:.2f} ns/element, numpy {c_numpy:.2f} ns/element, "
          f"{c_numpy / c_torch:.1f}x (an EF grid step takes 2 x 10 layers of these)")
    rows += [("cos", "float64 (100, 200)", "torch", c_torch, "ns/element"),
             ("cos", "float64 (100, 200)", "numpy", c_numpy, "ns/element")]
    if not args.no_grid_check:
        print(f"{'grid check, lasa/Angle, 100 starts, 300 s':38s} {'fixed step s':>15s} {'default s':>10s} {'ratio':>7s} "
              f"{'failed (fixed/default)':>23s}")
        for name, t_old, t_new, f_old, f_new in bench_grid_check(threads=torch.get_num_threads()):
            print(f"{name:38s} {t_old:15.2f} {t_new:10.2f} {t_old / t_new:6.1f}x {f'{f_old} / {f_new}':>23s}")
            rows += [("grid check", name, "fixed step, every start to the horizon", t_old, "s"),
                     ("grid check", name, "adaptive, arrived starts out", t_new, "s")]
    if not args.no_export:
        print(f"{'single-state policy query':38s} {'path':>18s} {'p50 us':>9s} {'p99 us':>9s}")
        for what, path, lat in bench_policy():
            print(f"{what:38s} {path:>18s} {lat['p50_us']:9.1f} {lat['p99_us']:9.1f}")
            rows += [("single-state query", what, path, lat["p50_us"], "us p50"),
                     ("single-state query", what, path, lat["p99_us"], "us p99")]
    if not args.no_robot:
        try:
            from geods_cli.robot.bench import bench_controllers
        except ImportError:
            print("robot: not installed (skipped)")
        else:
            for name, parts in bench_controllers().items():
                rows += [("control tick", name, part, value, part.rsplit("_", 1)[-1]) for part, value in parts.items()]
    out = args.csv or f"runs/bench/{datetime.now():%Y-%m-%d_%H-%M-%S}.csv"
    _write_csv(rows, out)
    print(f"written: {out}")


if __name__ == "__main__":
    main()
