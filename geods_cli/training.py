"""Full-batch training of a dynamical system on demonstrations: ``fit(model, data, settings)``.

Writes no files: checkpointing goes through the ``on_checkpoint`` callback, so the caller (the
run layer) decides where state lands. Losses (the paper's, docs/design.md §4):

* first order:  MSE(f(x_m), ẋ_m)
* second order: MSE(f(x_m, ẋ_m), ẍ_m)

with Adam (weight decay λ = 1e-6, the paper's only regulariser) and ReduceLROnPlateau stepped
every iteration; training stops after ``max_epochs`` iterations, when |Δloss| ≤ ``tol`` for
``tol_patience`` consecutive iterations (in float32 two equal losses of an oscillating run would
otherwise stop it by chance), or, with ``stall_window`` = W set, when it no longer improves: the
lowest loss after iteration k is at least (1 − ``stall_improvement``) times the lowest loss after
iteration k − W (stop reason ``stalled``; :func:`stalled`).

With ``compile`` set, the loss and its backward run as one :func:`torch.compile` graph (inductor;
its artefacts cached on disk under ``$TORCHINDUCTOR_CACHE_DIR``, by default
``~/.cache/geods/torchinductor``, so a later process skips the compile); where compiling fails (no
C++ compiler, an unsupported platform) training continues in eager mode after one warning line
(:func:`loss_and_backward`). Adam and the scheduler stay eager.

Before the first iteration :func:`fit` sets glibc's allocator to keep freed memory in the process
(:func:`keep_freed_memory`): each full-batch iteration then reuses the last one's activation
memory instead of having the kernel map it in again, page by page.

The returned model is the last iterate, as in the authors' code. At a constant learning rate Adam's
full-batch loss spikes now and then (docs/findings.md §3), and the last iterate can land on
one; ``keep_best`` returns instead the iterate with the lowest training loss seen (every
iteration's loss is the full-batch loss of the parameters it was computed at, so this is the
training objective's best point, not a validation choice). The optimisation itself is unchanged:
the same iterates, bit for bit.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import torch
from torch import Tensor

from geods_cli.config import TrainSettings
from geods_cli.errors import TrainingDiverged

DTYPES = {"float32": torch.float32, "float64": torch.float64}


@dataclass
class TrainData:
    """Stacked training samples: x, v (and a for second order), each (M, d)."""

    x: Tensor
    v: Tensor
    a: Tensor | None = None

    def to(self, dtype: torch.dtype) -> "TrainData":
        return TrainData(self.x.to(dtype), self.v.to(dtype), None if self.a is None else self.a.to(dtype))


@dataclass
class History:
    """Per-iteration loss, learning rate and wall time (seconds since the start of fit)."""

    loss: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    stop_reason: str = ""
    kept_epoch: int | None = None  # keep_best: the iterate returned (0 = the start), None: the last one
    kept_loss: float | None = None  # keep_best: its training loss

    def as_dict(self) -> dict:
        d = {"loss": self.loss, "lr": self.lr, "seconds": self.seconds, "stop_reason": self.stop_reason}
        if self.kept_epoch is not None:
            d.update(kept_epoch=self.kept_epoch, kept_loss=self.kept_loss)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "History":
        return cls(list(d["loss"]), list(d["lr"]), list(d["seconds"]), str(d.get("stop_reason", "")),
                   d.get("kept_epoch"), d.get("kept_loss"))

    @property
    def final_loss(self) -> float:
        """The training loss of the returned model: the kept iterate's, else the last computed one."""
        if self.kept_loss is not None:
            return self.kept_loss
        return self.loss[-1] if self.loss else float("nan")


@dataclass
class TrainState:
    """Everything needed to continue training bit-for-bit: see :func:`fit`'s ``state``."""

    model: dict
    optimizer: dict
    scheduler: dict
    epoch: int
    history: dict
    rng: Tensor
    best: dict | None = None  # keep_best: {"loss", "epoch", "model"} of the lowest-loss iterate so far


def use_threads(settings: TrainSettings) -> None:
    """Set torch's thread count to ``settings.threads`` (0 or None: leave it); :func:`fit` does it first."""
    if settings.threads:
        torch.set_num_threads(settings.threads)


#: glibc's ``mallopt`` parameter numbers (malloc.h) and the values :func:`keep_freed_memory` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TRIM_THRESHOLD = 1 << 30  # bytes free at the top of the heap before glibc gives them back to the kernel
_MMAP_THRESHOLD = 32 << 20  # blocks at least this large get a fresh mmap each; glibc's largest allowed value


def keep_freed_memory() -> bool:
    """Keep the memory that freed tensors leave in this process for the next allocations (glibc on
    Linux; elsewhere nothing happens and the result is False). :func:`fit` does it first.

    torch's CPU allocator takes every tensor from malloc. glibc serves a large block either with a
    fresh ``mmap`` (blocks above ``M_MMAP_THRESHOLD``, unmapped again on free) or from the heap,
    whose free top it hands back to the kernel once it exceeds ``M_TRIM_THRESHOLD``; both
    thresholds start at 128 KiB and adapt. A full-batch iteration allocates and frees the same
    multi-MiB activations (the Euclideanizing Flow's (points × features) cos/sin per layer) every
    time, so with the defaults the kernel maps them in again, page by page and zero-filled, in
    every iteration. Fixed thresholds (blocks up to 32 MiB from the heap, up to 1 GiB of free heap
    kept) let each iteration reuse the last one's memory: the process keeps its peak heap, and no
    number changes (where a tensor lives does not change what is computed in it).
    """
    import ctypes
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))


LOSSES = {"mse": torch.nn.functional.mse_loss, "smooth_l1": torch.nn.functional.smooth_l1_loss}


def loss_fn(model: torch.nn.Module, data: TrainData, kind: str = "mse") -> Tensor:
    """MSE (or SmoothL1) of the predicted velocity (order 1) or acceleration (order 2)."""
    crit = LOSSES[kind]
    if model.order == 1:
        return crit(model(data.x), data.v)
    if data.a is None:
        raise ValueError("second-order training needs accelerations")
    return crit(model(data.x, data.v), data.a)


def loss_and_backward(model: torch.nn.Module, data: TrainData, kind: str, compile: bool) -> Callable[[], Tensor]:
    """A function that computes the training loss, back-propagates it into the parameters' ``.grad``
    and returns the (detached) loss: eager, or compiled by :func:`torch.compile` when ``compile``.
    A compile that fails at the first call logs one warning line and the eager function takes over."""

    def eager() -> Tensor:
        loss = loss_fn(model, data, kind)
        loss.backward()
        return loss.detach()

    if not compile:
        return eager
    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "geods", "torchinductor"))
    compiled = torch.compile(eager, dynamic=False)
    state = {"fn": None}

    def first_then_compiled() -> Tensor:
        if state["fn"] is not None:
            return state["fn"]()
        try:
            with warnings.catch_warnings():  # inductor's own use of a torch API it deprecated, once per compile
                warnings.filterwarnings("ignore", message=r"`torch\._prims_common\.check` is deprecated",
                                        category=FutureWarning)
                out = compiled()
            state["fn"] = compiled
        except Exception as err:  # noqa: BLE001 — any compiler failure: eager is always correct
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            logging.getLogger("geods").warning(
                "train.compile: torch.compile failed (%s); training in eager mode (set train.compile=false to skip the attempt)",
                reason[:200])
            for p in model.parameters():
                p.grad = None
            state["fn"] = eager
            out = eager()
        return out

    return first_then_compiled


def make_optimizer(model: torch.nn.Module, s: TrainSettings):
    """Adam (fused into one kernel over all parameters: the same update within float32 rounding, a
    fraction of the per-tensor loop's time) and ReduceLROnPlateau."""
    opt = torch.optim.Adam(model.parameters(), lr=s.lr, weight_decay=s.weight_decay, fused=True)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
        opt, mode="min", factor=s.plateau_factor, patience=s.plateau_patience, threshold=s.plateau_threshold
    )
    return opt, sched


def fit(
    model: torch.nn.Module,
    data: TrainData,
    settings: TrainSettings,
    *,
    state: TrainState | None = None,
    on_epoch: Callable[[int, float, float], None] | None = None,
    on_checkpoint: Callable[[TrainState], None] | None = None,
) -> History:
    """Train ``model`` in place and return the loss history.

    Parameters
    ----------
    model : DynamicalSystem
        Trained in ``settings.dtype``.
    data : TrainData
    settings : TrainSettings
    state : TrainState, optional
        Resume from a saved state (model, optimiser, scheduler, epoch, history, RNG): the
        continued run reproduces the uninterrupted one.
    on_epoch : callable(epoch, loss, lr), optional
        Progress hook, called after every iteration.
    on_checkpoint : callable(TrainState), optional
        Called every ``settings.checkpoint_every`` iterations, at the end, on divergence (with the
        last good state) and on KeyboardInterrupt (then the interrupt is re-raised).

    Raises
    ------
    TrainingDiverged
        The loss became NaN/inf or exceeded ``divergence_factor`` × its initial value; the model
        holds the last good parameters and ``on_checkpoint`` has received them.
    """
    dtype = DTYPES[settings.dtype]
    use_threads(settings)
    keep_freed_memory()
    model.to(dtype)
    model.train()
    data = data.to(dtype)
    opt, sched = make_optimizer(model, settings)
    history = History()
    epoch = 0
    if state is not None:
        model.load_state_dict(state.model)
        opt.load_state_dict(state.optimizer)
        sched.load_state_dict(state.scheduler)
        history = History.from_dict(state.history)
        history.stop_reason = ""
        epoch = state.epoch
        torch.set_rng_state(state.rng)
    best = _clone(state.best) if state is not None and state.best is not None else None

    def snapshot() -> TrainState:
        return TrainState(
            model={k: v.detach().clone() for k, v in model.state_dict().items()},
            optimizer=_clone(opt.state_dict()),
            scheduler=dict(sched.state_dict()),
            epoch=epoch,
            history=history.as_dict(),
            rng=torch.get_rng_state(),
            best=_clone(best) if best is not None else None,
        )

    good = snapshot()
    lowest = list(itertools.accumulate(history.loss, min))  # running minimum of the loss (the stall rule)
    calm = trailing_calm(history.loss, settings.tol)  # consecutive iterations with |Δloss| ≤ tol (a resume continues the count)
    t0 = time.perf_counter() - (history.seconds[-1] if history.seconds else 0.0)
    reference = history.loss[0] if history.loss else None
    step_loss = loss_and_backward(model, data, settings.loss, settings.compile)
    try:
        while epoch < settings.max_epochs:
            opt.zero_grad(set_to_none=True)
            value = float(step_loss())  # the loss at the current parameters; gradients in .grad
            if reference is None:
                reference = value
            if not math.isfinite(value) or value > settings.divergence_factor * max(reference, 1e-30):
                model.load_state_dict(good.model)
                history.stop_reason = "diverged"
                good.history = history.as_dict()
                if on_checkpoint:
                    on_checkpoint(good)
                raise TrainingDiverged(
                    f"training diverged at epoch {epoch} (loss {value:.3g}); kept the last good state of epoch "
                    f"{good.epoch}; lower train.lr or set train.grad_clip"
                )
            if settings.keep_best and (best is None or value < best["loss"]):
                best = {"loss": value, "epoch": epoch, "model": _params(model)}
            if settings.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), settings.grad_clip)
            opt.step()
            sched.step(value)
            epoch += 1
            history.loss.append(value)
            history.lr.append(opt.param_groups[0]["lr"])
            history.seconds.append(time.perf_counter() - t0)
            if on_epoch:
                on_epoch(epoch, value, history.lr[-1])
            calm = calm + 1 if len(history.loss) > 1 and abs(history.loss[-1] - history.loss[-2]) <= settings.tol else 0
            if calm >= settings.tol_patience:
                history.stop_reason = "converged"
                break
            lowest.append(value if not lowest else min(lowest[-1], value))
            if settings.stall_window and stalled(lowest, settings.stall_window, settings.stall_improvement):
                history.stop_reason = "stalled"
                break
            if settings.checkpoint_every and epoch % settings.checkpoint_every == 0:
                good = snapshot()
                if on_checkpoint:
                    on_checkpoint(good)
    except KeyboardInterrupt:
        history.stop_reason = "interrupted"
        if on_checkpoint:
            on_checkpoint(snapshot())
        raise
    if not history.stop_reason:
        history.stop_reason = "max_epochs"
    if settings.keep_best:
        _keep_best(model, data, settings, best, epoch, history)
    if on_checkpoint:
        on_checkpoint(snapshot())
    model.eval()
    return history


def _params(model: torch.nn.Module) -> dict:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def stalled(lowest: list[float], window: int, improvement: float) -> bool:
    """True when the running minimum of the loss, ``lowest[i] = min(loss[:i + 1])``, improved by less
    than the fraction ``improvement`` over the last ``window`` iterations:
    lowest[-1] > (1 − improvement) · lowest[-1 − window]. A function of the history alone, so a
    resumed training stops where an uninterrupted one does."""
    return len(lowest) > window and lowest[-1] > (1.0 - improvement) * lowest[-1 - window]


def trailing_calm(losses: list[float], tol: float) -> int:
    """The number of trailing iterations of ``losses`` whose change from the one before is ≤ ``tol``:
    the convergence count the loop had reached after them (0 for an empty or fresh history)."""
    n = 0
    for i in range(len(losses) - 1, 0, -1):
        if abs(losses[i] - losses[i - 1]) > tol:
            break
        n += 1
    return n


def _keep_best(model, data: TrainData, settings: TrainSettings, best: dict | None, epoch: int, history: History) -> None:
    """Load the lowest-loss iterate into ``model`` (the last one included, whose loss the loop did
    not compute) and record which it was in ``history``."""
    last = float(loss_fn(model, data, settings.loss).detach())
    if best is not None and best["loss"] < last:
        model.load_state_dict(best["model"])
        history.kept_epoch, history.kept_loss = int(best["epoch"]), float(best["loss"])
    else:
        history.kept_epoch, history.kept_loss = epoch, last


def _clone(obj):
    if isinstance(obj, Tensor):
        return obj.detach().clone()
    if isinstance(obj, dict):
        return {k: _clone(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clone(v) for v in obj]
    return obj
