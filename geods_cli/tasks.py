"""The commands as plain functions of a typed config: generate, train, evaluate.

Each ``run_<command>(cfg)`` creates its run directory (:mod:`geods_cli.runs`), does the work,
writes metrics and figures, and returns the run directory. The CLI only parses and reports.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from geods_cli import runs
from geods_cli.config import EvaluateConfig, GenerateConfig, TrainConfig, saved_train_config, to_dict, typed
from geods_cli.errors import ConfigError, DataError, Interrupted, RunError, TrainingDiverged
from geods_cli.report import write_tables
from geods_cli.training import DTYPES, History, TrainData, TrainState, fit, use_threads

# --------------------------------------------------------------------------- generate


def run_generate(cfg: GenerateConfig) -> Path:
    from geods_cli.data import generate_dataset, load_dataset
    from geods_cli.plots import demonstrations

    seed = cfg.seed if cfg.dataset == "arm2_random" else None
    tag = cfg.dataset.replace("/", "-") + (f"_s{cfg.seed}" if seed is not None else "")
    t0 = time.perf_counter()
    folder = generate_dataset(cfg.dataset, Path(cfg.root), seed=seed, overwrite=cfg.overwrite)
    run_dir = runs.start_run("generate", to_dict(cfg), None, tag, cfg.seed)
    ds = load_dataset(folder)
    runs.write_metrics(run_dir, {
        "dataset": ds.name, "folder": str(folder), "trajectories": len(ds),
        "rows": int(sum(len(t) for t in ds.trajectories)), "dim": ds.dim, "seconds": time.perf_counter() - t0,
    })
    demonstrations(ds, run_dir / runs.FIGURES)
    runs.log.info("wrote %s", folder)
    print(f"dataset: {folder}")
    return run_dir


# --------------------------------------------------------------------------- train


def _prepare_data(cfg: TrainConfig):
    from geods_cli.data import apply_timing, preprocess, resolve_dataset, split

    kw = {"dt": cfg.data.dt} if cfg.data.dt is not None else {}
    name = cfg.dataset
    seed = cfg.dataset_seed if name == "arm2_random" else None
    ds = resolve_dataset(name, Path(cfg.data.root), seed=seed, **kw)
    ds, _ = apply_timing(ds, cfg.data.timing, cfg.data.retime_gain, cfg.data.retime_speed)
    ds = preprocess(ds, cfg.data.n_points, cfg.data.end_spread_warning)
    train, test = split(ds, cfg.split_seed, cfg.data.n_train, cfg.data.split_index)
    return train, test


def _train_data(model, train, settle: float = 0.0, scale: float = 1.0) -> TrainData:
    """The stacked training samples, positions and their derivatives multiplied by ``scale``."""
    from geods_cli.data import settle_dataset, stack

    x, v, a = stack(settle_dataset(train, settle))
    if model.order == 2 and a is None:
        raise DataError(
            f"dataset '{train.name}' has no accelerations, which second-order training needs; "
            "add a1..ad columns or train model=first_order"
        )
    t = lambda arr: None if arr is None else torch.as_tensor(arr * scale, dtype=torch.float64)  # noqa: E731
    return TrainData(t(x), t(v), t(a) if model.order == 2 else None)


def _length_scale(cfg: TrainConfig, model, train) -> float:
    """The factor training multiplies positions by (``data.length_scale``, None: auto): manifold models
    (whose ψ can be rescaled back exactly, :meth:`geods_cli.geometry.mlp.PsiMLP.rescale`) only."""
    from geods_cli.data import auto_length_scale

    from geods_cli.dynamics.systems import ManifoldDS
    from geods_cli.geometry.mlp import PsiMLP

    if not (isinstance(model, ManifoldDS) and isinstance(model.embedding, PsiMLP)):
        return 1.0
    return float(cfg.data.length_scale) if cfg.data.length_scale is not None else auto_length_scale(train)


def _warm_start(model, data: TrainData, cfg: TrainConfig, progress: bool) -> tuple[History, object]:
    """``start=warm_start`` (:func:`geods_cli.models.warm_start`): the first-order flow on the same ψ
    and K fitted under the run's settings, as a first-order run with them would be. Interrupted
    here, nothing is saved yet: the command is simply rerun."""
    from geods_cli.models import damping_config, warm_start

    settings = replace(cfg.train, warm_start=False, checkpoint_every=0)  # as a first-order run with these settings
    runs.log.info("warm start: first order on the same psi and K")
    try:
        return warm_start(model, lambda first: _fit_with_progress(first, TrainData(data.x, data.v), settings, None,
                                                                  None, progress), damping_config(cfg.model))
    except KeyboardInterrupt:
        raise Interrupted("training interrupted during the first-order warm start (nothing saved yet); "
                          "rerun the same command") from None


def _start(model, kind: str, data: TrainData, cfg: TrainConfig, scale: float, progress: bool):
    """Start ``model`` (in training units, ×``scale``) as ``kind`` says (geods_cli.models); returns the
    warm start's history and first-order model, or (None, None)."""
    from geods_cli.models import damping_config, descent_start, start_from

    damping = damping_config(cfg.model)
    if kind == "from_run":  # (loading the source run builds a model: the seed is set again after it)
        start_from(model, runs.load_run(cfg.init_from).model, cfg.init_from, damping, scale)
    torch.manual_seed(cfg.seed)  # the fit (and a warm start's) draws from the run's seed, whatever the start
    if kind == "descent" or (kind == "warm_start" and cfg.model.stiffness.init_mode == "descent"):
        descent_start(model, data.x, data.v, cfg.model.stiffness, damping)
        runs.log.info("stiffness start from the demonstrations' descent: eigenvalues %s",
                      [round(float(e), 4) for e in torch.linalg.eigvalsh(model.stiffness().detach().double())])
    return _warm_start(model, data, cfg, progress) if kind == "warm_start" else (None, None)


def _note(text: str) -> None:
    """A default the run applied that the user should know of: the run's log and one line on stderr."""
    runs.log.info(text)
    print(f"note: {text}", file=sys.stderr)


def _history_csv(path: Path, history: History) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch", "loss", "lr", "seconds"])
        for i, (l, lr, s) in enumerate(zip(history.loss, history.lr, history.seconds), 1):
            w.writerow([i, repr(l), repr(lr), f"{s:.6f}"])


def run_train(cfg: TrainConfig, progress: bool = True) -> Path:
    """``geods train``: prepare the data, build the model, start it (:func:`geods_cli.models.resolve_start`),
    fit, save. The run's config.yaml records the start and the training settings that ran."""
    from geods_cli.data import load_dataset, save_dataset, start_distances
    from geods_cli.models import build_model, prepare, resolve_start

    state, resumed = None, {}
    if cfg.resume:
        run_dir = Path(cfg.resume)
        saved = runs.read_yaml(run_dir / runs.CONFIG)
        if saved.pop("command", None) != "train":
            raise RunError(f"{run_dir} is not a train run; pass the directory of an interrupted geods train")
        cfg = typed(TrainConfig, saved_train_config(saved))
        ck = runs.load_checkpoint(run_dir)
        state, stop = ck.state, ck.state.history.get("stop_reason")
        if stop in ("converged", "stalled", "max_epochs") and state.epoch >= 1:
            raise RunError(f"{run_dir} already finished ({stop}); nothing to resume")
        resumed = {"length_scale": ck.length_scale, "warm_start": ck.warm_start}
        parts = ck.numerics  # the numerics of each part of the run
        train, test = load_dataset(run_dir / runs.DATA / "train"), load_dataset(run_dir / runs.DATA / "test")
        runs.setup_logging(run_dir).info("resuming at epoch %d", state.epoch)
    else:
        train, test = _prepare_data(cfg)
        parts = []
    kind = resolve_start(cfg)
    reach = start_distances(train, test)  # how far the split asks the model to extrapolate

    use_threads(cfg.train)  # what fit will set, so that the numerics recorded are those it trains under
    parts = runs.add_numerics(parts, state.epoch if state else 0)
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.model, train.dim, train.attractor).to(DTYPES[cfg.train.dtype])
    scale = resumed["length_scale"] if state is not None else _length_scale(cfg, model, train)
    if scale != 1.0:  # train in scaled units, applied here once; runs.load_run maps the model back exactly
        with torch.no_grad():
            model.attractor.mul_(scale)
    data = _train_data(model, train, cfg.data.settle_tail, scale)
    settings = prepare(model, cfg.train, data)
    if state is None:  # config.yaml: the settings and the start that run
        tag = f"{cfg.dataset.replace('/', '-')}_{cfg.model.kind}_s{cfg.seed}" + (f"_{cfg.name}" if cfg.name else "")
        run_dir = runs.start_run("train", to_dict(replace(cfg, start=kind, train=settings)), cfg.run_dir, tag, cfg.seed)
        save_dataset(train, run_dir / runs.DATA / "train")
        save_dataset(test, run_dir / runs.DATA / "test")
        if "timing" in train.meta:
            _note(f"the demonstrations pause, so they are retimed: the same paths at the speed "
                  f"min({cfg.data.retime_gain:g}/s × d, {train.meta['timing']['retime_speed']:.4g} {train.units or 'units'}/s), "
                  "d the distance to the end (data.timing=recorded keeps the recorded timing)")
        _note(f"split: the test demonstrations start up to {100 * reach['test_start_distance']:.2g} % of the data's "
              f"extent from the nearest training start (the training starts lie {100 * reach['train_start_spacing']:.2g} % "
              "apart, median); far beyond that the test asks the model to extrapolate")
        if scale != 1.0:
            _note(f"training on positions x {scale:g} (an extent of order 1; data.length_scale=1 keeps the data's "
                  "units); the saved model is in the data's units")
    warm = first = None
    if state is None:
        warm, first = _start(model, kind, data, cfg, scale, progress)
        runs.log.info("start: %s", kind)

    if warm is not None:  # the first-order fit, kept for the second order's deployed form
        first_state = {k: v.detach().clone() for k, v in first.state_dict().items()}
    else:
        first_state = resumed.get("warm_start")

    def checkpoint(s: TrainState) -> None:
        runs.save_checkpoint(run_dir, runs.Checkpoint(s, parts, first_state, scale))

    try:
        history = _fit_with_progress(model, data, settings, state, checkpoint, progress)
    except KeyboardInterrupt:
        epoch = runs.load_checkpoint(run_dir).state.epoch
        runs.log.warning("interrupted at epoch %d", epoch)
        raise Interrupted(
            f"training interrupted at epoch {epoch}; state saved in {run_dir}; "
            f"continue with: geods train resume={run_dir}", run_dir=run_dir
        ) from None
    except TrainingDiverged as err:
        epoch = runs.load_checkpoint(run_dir).state.epoch
        runs.write_metrics(run_dir, {"diverged": True, "epochs": epoch, "final_loss": float("nan")})
        raise TrainingDiverged(f"{err} (run: {run_dir})", run_dir=run_dir) from None
    wall = time.perf_counter() - t0
    n_epochs = len(history.loss)
    train_seconds = history.seconds[-1] if history.seconds else 0.0
    metrics = {
        "final_loss": history.final_loss,
        "epochs": n_epochs,
        "train_seconds": train_seconds,
        "seconds_per_epoch": train_seconds / max(n_epochs, 1),
        "stop_reason": history.stop_reason,
        "diverged": False,
        "n_train_points": int(data.x.shape[0]),
        "n_parameters": int(sum(p.numel() for p in model.parameters())),
        "dataset": cfg.dataset,
        "timing": "retimed" if "timing" in train.meta else "recorded",
        "length_scale": scale,
        "start": kind,
        **reach,
        "model": cfg.model.kind,
        "order": int(model.order),
        "dim": int(train.dim),
        "seed": cfg.seed,
        "wall_seconds": wall,
        "numerics": runs.numerics_of(parts, n_epochs),  # what decides the floating-point results (same string: same bits)
    }
    if history.kept_epoch is not None:
        metrics["kept_epoch"] = history.kept_epoch
    if warm is not None:
        metrics.update(warm_start_epochs=len(warm.loss), warm_start_seconds=warm.seconds[-1] if warm.seconds else 0.0,
                       warm_start_loss=warm.final_loss)
    runs.write_metrics(run_dir, metrics)
    _history_csv(run_dir / runs.HISTORY, history)
    from geods_cli.plots import loss_curve

    loss_curve(history.as_dict(), run_dir / runs.FIGURES)
    runs.log.info("trained %d epochs in %.1f s, final loss %.3g (%s)", n_epochs, train_seconds, metrics["final_loss"], history.stop_reason)
    return run_dir


def _fit_with_progress(model, data, settings, state, checkpoint, progress: bool) -> History:
    if not progress:
        return fit(model, data, settings, state=state, on_checkpoint=checkpoint)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    cols = (TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(), TextColumn("loss {task.fields[loss]:.3e}"),
            TextColumn("lr {task.fields[lr]:.1e}"), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*cols, console=Console(stderr=True), transient=False) as bar:
        start = 0 if state is None else state.epoch
        task = bar.add_task("train", total=settings.max_epochs, completed=start, loss=float("nan"), lr=settings.lr)

        def on_epoch(epoch: int, loss: float, lr: float) -> None:
            if epoch % 10 == 0 or epoch == settings.max_epochs:
                bar.update(task, completed=epoch, loss=loss, lr=lr)

        hist = fit(model, data, settings, state=state, on_epoch=on_epoch, on_checkpoint=checkpoint)
        bar.update(task, completed=len(hist.loss), total=len(hist.loss) if hist.stop_reason in ("converged", "stalled") else settings.max_epochs)
        return hist


# --------------------------------------------------------------------------- evaluate


def _deployed(loaded, spec):
    """The deployed form of ``loaded`` under ``spec`` (:func:`geods_cli.deployment.deploy`), or None
    when its first-order reference run moved or is gone (logged: the plain system stands)."""
    from geods_cli.deployment import deploy

    try:
        return deploy(loaded, spec)
    except (ConfigError, RunError) as err:
        runs.log.warning("no deployed form for run %s (%s)", loaded.path, err)
        return None


def _evaluated_model(loaded, cfg: EvaluateConfig):
    """The system the test rollouts measure and what it is: the trained model, or
    (``eval.system=deployed``) its deployed form (a one-line config error when it has none)."""
    if cfg.eval.system == "trained":
        return loaded.model, "trained"
    deployed = _deployed(loaded, cfg.deploy)
    if deployed is None or not deployed.deployed:
        why = "see the log" if deployed is None else deployed.form
        raise ConfigError(f"eval.system=deployed: run {loaded.path} ({loaded.config.model.kind}) has no deployed form "
                          f"({why}); use eval.system=trained")
    runs.log.info("evaluate: the deployed form, %s", deployed.form)
    return deployed.system, deployed.form


def grid_check(loaded, settings, spec) -> dict:
    """The grid-start check of a trained run (:func:`geods_cli.stability.stability_check` over all its
    demonstrations' positions, about ``check_grid``² starts in any dimension): ``check_reached`` (the
    share of the grid's starts that reach x* within the horizon), ``check_starts``,
    ``check_diverged``, and the same of its deployed form under ``spec``
    (``check_reached_deployed``, ...; :func:`geods_cli.deployment.deploy`) where it has one."""
    from geods_cli.stability import stability_check

    points = np.concatenate([t.x for t in (*loaded.train.trajectories, *loaded.test.trajectories)])
    per_axis = max(2, round(settings.check_grid ** (2.0 / points.shape[1])))
    kw = dict(grid=per_axis, margin=settings.check_margin, tol=settings.check_tol,
              horizon=settings.check_horizon, dt=settings.dt)
    systems = {"": loaded.model}
    deployed = _deployed(loaded, spec)
    if deployed is not None and deployed.deployed:
        systems["_deployed"] = deployed.system
    out = {}
    for suffix, system in systems.items():
        r = stability_check(system, points, **kw)
        out.update({f"check_reached{suffix}": 1.0 - r.n_failed / r.n_starts, f"check_starts{suffix}": r.n_starts,
                    f"check_diverged{suffix}": r.n_diverged})
    if deployed is not None:
        out["check_deployed_form"] = deployed.form
    runs.log.info("grid check: %s", json.dumps(out))
    return out


def run_evaluate(cfg: EvaluateConfig) -> Path:
    from geods_cli.evaluation import evaluate
    from geods_cli.plots import model_figures

    loaded = runs.load_run(cfg.run)
    tag = runs.run_tag(cfg.run) + (f"_{cfg.name}" if cfg.name else "")
    run_dir = runs.start_run("evaluate", to_dict(cfg), cfg.run_dir, tag, loaded.config.seed)
    model, system = _evaluated_model(loaded, cfg)
    res = evaluate(model, loaded.test, dt=cfg.eval.dt, horizon=cfg.eval.horizon, substeps=cfg.eval.substeps)
    s, c = res["summary"], cfg.eval.convention
    metrics = {
        "convention": c, "rmse": s[f"rmse_{c}"], "cs": s[f"cs_{c}"], "dtwd": s[f"dtwd_{c}"],
        "rmse_std": s[f"rmse_{c}_std"], "cs_std": s[f"cs_{c}_std"], "dtwd_std": s[f"dtwd_{c}_std"],
        "train_run": str(loaded.path), "model": loaded.config.model.kind, "dataset": loaded.config.dataset,
        "n_test": len(loaded.test), "system": system, **{k: v for k, v in s.items()},
    }
    if cfg.eval.check_grid:
        metrics.update(grid_check(loaded, cfg.eval, cfg.deploy))
    runs.write_metrics(run_dir, metrics)
    rows = res["per_trajectory"]
    keys = list(rows[0])
    write_tables(run_dir, "per_trajectory", rows, keys)
    write_tables(run_dir, "metrics", rows + [{"trajectory": "mean", **{k: s[k] for k in keys[1:]}}], keys)
    np.savez_compressed(run_dir / "rollouts.npz", x=res["rollouts"], dt=cfg.eval.dt, substeps=cfg.eval.substeps)
    if cfg.eval.figures:
        model_figures(model, loaded.train, loaded.test, res["rollouts"], run_dir / runs.FIGURES, n=cfg.eval.grid)
    runs.log.info("%s", json.dumps({k: metrics[k] for k in ("rmse", "cs", "dtwd", "convention")}))
    return run_dir
