"""The run directory: the only code that knows its layout (docs/design.md §7).

::

    runs/<command>/<timestamp>_<tag>/
        config.yaml        resolved configuration (plain YAML, read with a safe loader)
        provenance.json    git commit, package versions, seed, host, command line
        log.txt            the run's log
        metrics.json       flat numbers
        checkpoint.pt      (train) model, optimiser, scheduler, epoch, history, RNG state
        history.csv        (train) epoch, loss, lr, seconds
        data/train, data/test   (train) the preprocessed split, in the dataset folder format
        figures/           PNG + PDF

A run directory is never overwritten: creating one that exists is an error.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import torch
import yaml

from geods_cli.dynamics.systems import ManifoldDS, SecondOrderDS
from geods_cli.errors import RunError

RUNS_ROOT = Path("runs")
CONFIG, PROVENANCE, LOG, METRICS, CHECKPOINT, HISTORY = (
    "config.yaml", "provenance.json", "log.txt", "metrics.json", "checkpoint.pt", "history.csv",
)
FIGURES, DATA = "figures", "data"

log = logging.getLogger("geods")


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in text).strip("-")


STAMP_FORMAT = "%Y-%m-%d_%H-%M-%S"
"""The timestamp that starts an automatically named run directory (:func:`create_run_dir`)."""
_STAMP = re.compile(r"\d{4}-\d{2}-\d{2}_\d{2}-\d{2}-\d{2}_")


def run_tag(run_dir: str | Path) -> str:
    """The name of a run directory without the timestamp :func:`create_run_dir` starts it with
    (``2024-05-01_12-00-00_arm2_demo1_first_order_s0`` → ``arm2_demo1_first_order_s0``); a name
    without one, or with nothing after it, unchanged."""
    name = Path(run_dir).name
    match = _STAMP.match(name)
    return name[match.end():] if match and match.end() < len(name) else name


def create_run_dir(command: str, explicit: str | None = None, tag: str = "", root: Path | None = None) -> Path:
    """Create a new run directory and return it.

    ``explicit`` (the user's ``run_dir=``) must not exist yet; otherwise the directory is
    ``<root>/<command>/<YYYY-mm-dd_HH-MM-SS>_<tag>`` with a numeric suffix on a collision.
    """
    if explicit:
        path = Path(explicit)
        if path.exists():
            raise RunError(f"run directory {path} already exists; choose another run_dir or leave it unset")
        path.mkdir(parents=True)
        return path
    base = (root or RUNS_ROOT) / command
    base.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now().strftime(STAMP_FORMAT)
    name = f"{stamp}_{_slug(tag)}" if tag else stamp
    for i in range(1000):
        path = base / (name if i == 0 else f"{name}_{i}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise RunError(f"could not create a fresh run directory under {base}")


class _RunLog(logging.FileHandler):
    """The handler writing a run's ``log.txt`` (one at a time: the next run's replaces it)."""


def setup_logging(run_dir: Path) -> logging.Logger:
    """Log to ``run_dir/log.txt`` (everything) and stderr (warnings).

    The logger is re-enabled first: a ``logging.config.dictConfig`` with
    ``disable_existing_loggers`` (Hydra's ``disabled`` logging configs, some libraries) switches
    it off for good, which would leave every table job's ``log.txt`` empty."""
    log.disabled = False
    log.setLevel(logging.INFO)
    for h in list(log.handlers):
        if isinstance(h, _RunLog):
            log.removeHandler(h)
            h.close()
    fh = _RunLog(run_dir / LOG)
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(fh)
    log.propagate = False
    return log


def write_yaml(path: Path, data: dict) -> None:
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise RunError(f"{path} is missing; is {path.parent} a geods run directory?") from None
    except yaml.YAMLError as err:
        raise RunError(f"{path} is not valid YAML ({str(err).splitlines()[0]}); restore or re-create the run") from None
    if not isinstance(data, dict):
        raise RunError(f"{path} does not hold a mapping; restore or re-create the run")
    return data


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


CPUINFO = Path("/proc/cpuinfo")


def cpu_info() -> dict[str, str]:
    """The first processor's fields of :data:`CPUINFO`, keys lower-cased (empty where there is none)."""
    info: dict[str, str] = {}
    try:
        for line in CPUINFO.read_text().splitlines():
            if not line.strip():
                break
            key, _, value = line.partition(":")
            info[key.strip().lower()] = value.strip()
    except OSError:
        pass
    return info


def memory_total() -> str | None:
    """The machine's memory from ``/proc/meminfo`` ("23.5 GiB"), or None where it cannot be read."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                return f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return None


NUMERICS_NOT_RECORDED = "not recorded"  # a training or job record from before numerics were kept


def numerics() -> str:
    """What decides a training's floating-point results on a CPU, as one string.

    The same job gives bit-identical results wherever this string is the same, and differs in the
    last bits where it is not, which 5000 Adam epochs amplify (docs/findings.md §4): torch's
    version, the kernel set it dispatched to, the CPU vendor (MKL's code paths differ between
    vendors) and the thread count (the order of parallel reductions). Job records carry it so
    that a table built from a cache says when its jobs came from different numerics. A training
    resumed (``resume=``) under other numerics than it started with records every part
    (:func:`numerics_of`).
    """
    try:
        capability = torch.backends.cpu.get_cpu_capability()
    except (AttributeError, RuntimeError):
        capability = "unknown"
    vendor = cpu_info().get("vendor_id") or platform.machine()
    threads = torch.get_num_threads()
    return f"torch {torch.__version__}, {capability} kernels, {vendor}, {threads} thread{'s' if threads != 1 else ''}"


def add_numerics(segments: list, epoch: int) -> list:
    """``segments`` ([first epoch, :func:`numerics`] pairs, oldest first) with this process's numerics
    appended from ``epoch`` on, unless the last part already ran under them (a new list)."""
    here = numerics()
    segments = [list(s) for s in segments]
    if not segments or segments[-1][1] != here:
        segments.append([int(epoch), here])
    return segments


def numerics_of(segments: list, epochs: int) -> str:
    """One string for a training that ran under the numerics of ``segments`` (see :func:`add_numerics`).

    The same string as :func:`numerics` when every part ran under the same ones; otherwise each part
    with its epochs, e.g. ``"torch …, 1 thread (epochs 1-3000) + torch …, 2 threads (epochs 3001-5000)"``,
    so that a table counts such a training apart from both.
    """
    names = {s[1] for s in segments}
    if len(names) <= 1:
        return next(iter(names), NUMERICS_NOT_RECORDED)
    ends = [s[0] for s in segments[1:]] + [int(epochs)]
    return " + ".join(f"{name} (epochs {start + 1}-{end})" for (start, name), end in zip(segments, ends))


def provenance(seed: int | None = None) -> dict:
    from importlib import metadata

    versions = {}
    for pkg in ("geods", "torch", "numpy", "hydra-core", "tslearn", "pin", "pybullet", "osqp"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "git_commit": _git_commit(),
        "versions": versions,
        "python": sys.version.split()[0],
        "seed": seed,
        "host": platform.node(),
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, torch threads {torch.get_num_threads()}",
        "argv": sys.argv,
        "started": datetime.now().isoformat(timespec="seconds"),
    }


def start_run(command: str, config: dict, explicit: str | None, tag: str, seed: int | None) -> Path:
    """Create the directory and write config, provenance and the log header."""
    run_dir = create_run_dir(command, explicit, tag)
    write_yaml(run_dir / CONFIG, {"command": command, **config})
    (run_dir / PROVENANCE).write_text(json.dumps(provenance(seed), indent=2))
    setup_logging(run_dir).info("geods %s: %s", command, run_dir)
    return run_dir


def write_metrics(run_dir: Path, metrics: dict) -> None:
    """metrics.json: flat keys, JSON numbers (NaN written as null)."""
    clean = {k: (None if isinstance(v, float) and v != v else v) for k, v in metrics.items()}
    tmp = run_dir / f"{METRICS}.{os.getpid()}.tmp"  # one temp file per writer: two writers never share one
    tmp.write_text(json.dumps(clean, indent=2, sort_keys=True))
    os.replace(tmp, run_dir / METRICS)


def read_metrics(run_dir: Path) -> dict:
    try:
        return json.loads((Path(run_dir) / METRICS).read_text())
    except FileNotFoundError:
        raise RunError(f"{Path(run_dir) / METRICS} is missing; the run did not finish") from None


# --------------------------------------------------------------------------- checkpoints


CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class Checkpoint:
    """``checkpoint.pt`` of a train run, typed: the state that continues the training bit for bit
    and what the run adds to it. On disk it is a plain dict of tensors, numbers, strings, lists and
    dicts (loadable with ``weights_only=True``), with the keys of :meth:`to_file`.

    Attributes
    ----------
    state : TrainState
        Model, optimiser and scheduler state, epoch, loss history, RNG state and the lowest-loss
        iterate (``train.keep_best``) of :func:`geods_cli.training.fit`.
    numerics : list
        ``[[first epoch, numerics string], ...]``: what decided the floating-point results of each
        part of the run (one part per start or resume; :func:`numerics`).
    warm_start : dict or None
        The state dict of the first-order fit a second order started from (``train.warm_start``),
        kept for its deployed form; None for other starts.
    length_scale : float
        The positions were multiplied by it for training; the model state is in those units
        (:func:`load_run` maps it back to the data's).
    """

    state: Any
    numerics: list
    warm_start: dict | None = None
    length_scale: float = 1.0

    def to_file(self) -> dict:
        """The dict ``torch.save`` writes."""
        s = self.state
        return {"format": CHECKPOINT_FORMAT, "model": s.model, "optimizer": s.optimizer, "scheduler": s.scheduler,
                "epoch": int(s.epoch), "history": s.history, "rng": s.rng, "best": s.best,
                "numerics": self.numerics, "warm_start": self.warm_start, "length_scale": float(self.length_scale)}

    @classmethod
    def from_file(cls, raw: Any, path: Path) -> "Checkpoint":
        """Check a loaded ``checkpoint.pt`` and type it (RunError naming ``path`` and what is wrong).
        Checkpoints written before the numerics were kept read as one part, not recorded."""
        from geods_cli.training import TrainState

        if not isinstance(raw, dict) or not isinstance(raw.get("model"), dict):
            raise RunError(f"checkpoint {path} has no model state; retrain or restore it")
        if int(raw.get("format", CHECKPOINT_FORMAT)) > CHECKPOINT_FORMAT:
            raise RunError(f"checkpoint {path} has format {raw['format']}, newer than this geods reads "
                           f"({CHECKPOINT_FORMAT}); upgrade geods")
        missing = [k for k in ("optimizer", "scheduler", "epoch", "history", "rng") if k not in raw]
        if missing:
            raise RunError(f"checkpoint {path} lacks {', '.join(missing)}; retrain or restore it")
        state = TrainState(raw["model"], raw["optimizer"], raw["scheduler"], int(raw["epoch"]), raw["history"],
                           raw["rng"], raw.get("best"))
        return cls(state, raw.get("numerics") or [[0, NUMERICS_NOT_RECORDED]], raw.get("warm_start"),
                   float(raw.get("length_scale", 1.0)))


def save_checkpoint(run_dir: Path, checkpoint: Checkpoint) -> Path:
    """Atomically write ``checkpoint.pt``."""
    path = Path(run_dir) / CHECKPOINT
    tmp = path.with_suffix(".pt.tmp")
    torch.save(checkpoint.to_file(), tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(run_dir: Path) -> Checkpoint:
    """Load ``checkpoint.pt`` safely (``weights_only=True``) and type it (:meth:`Checkpoint.from_file`)."""
    path = Path(run_dir) / CHECKPOINT
    if not path.is_file():
        raise RunError(f"checkpoint {path} is missing; train the run first (geods train) or pick another run")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # corrupt, truncated or not a checkpoint at all
        raise RunError(f"checkpoint {path} is corrupt or unreadable ({type(err).__name__}); retrain or restore it") from None
    return Checkpoint.from_file(raw, path)


# --------------------------------------------------------------------------- loading runs


@dataclass
class LoadedRun:
    """A trained run rebuilt from its directory alone.

    Attributes
    ----------
    path : Path
    config : TrainConfig
    model : DynamicalSystem
        In eval mode, float64.
    train, test : Dataset
        The preprocessed split the model was trained and is evaluated on.
    metrics : dict
    warm_start : FirstOrderDS or None
        A second order trained with ``train.warm_start``: the first-order flow fitted on its ψ and K
        before the second-order fit (float64, eval mode); None otherwise.
    """

    path: Path
    config: Any
    model: Any
    train: Any
    test: Any
    metrics: dict
    warm_start: Any = None

    # Convenience accessors for Python users -------------------------------------------------
    def field(self, x, v=None):
        """Evaluate the DS at a batch of states (numpy or torch, (B, d)); returns numpy."""
        import numpy as np

        xt = torch.as_tensor(np.asarray(x), dtype=torch.float64)
        with torch.no_grad():
            if self.model.order == 1:
                return self.model(xt).numpy()
            vt = torch.zeros_like(xt) if v is None else torch.as_tensor(np.asarray(v), dtype=torch.float64)
            return self.model(xt, vt).numpy()

    @property
    def attractor(self):
        return self.model.attractor.detach().numpy()

    @property
    def K(self):
        return self.model.stiffness().detach().numpy() if isinstance(self.model, ManifoldDS) else None

    @property
    def D(self):
        return self.model.damping().detach().numpy() if isinstance(self.model, SecondOrderDS) else None

    def psi(self, x):
        import numpy as np

        with torch.no_grad():
            return self.model.psi(torch.as_tensor(np.asarray(x), dtype=torch.float64)).numpy()

    def metric(self, x):
        import numpy as np

        with torch.no_grad():
            return self.model.metric(torch.as_tensor(np.asarray(x), dtype=torch.float64)).numpy()


def _unscale(model, scale: float) -> None:
    """A manifold DS trained on positions × ``scale``, in place, as the same DS in the data's units
    (:meth:`geods_cli.geometry.mlp.PsiMLP.rescale`; K and D are unchanged, x* divided)."""
    model.embedding.rescale(scale)
    with torch.no_grad():
        model.attractor.div_(scale)


def load_run(run_dir: str | Path) -> LoadedRun:
    """Rebuild a trained run (model, split, metrics) from its directory."""
    from geods_cli.config import TrainConfig, saved_train_config, typed
    from geods_cli.data import load_dataset
    from geods_cli.models import build_model

    path = Path(run_dir)
    if not path.is_dir():
        raise RunError(f"run directory {path} does not exist; pass the directory printed by geods train")
    raw = read_yaml(path / CONFIG)
    if raw.get("command") != "train":
        raise RunError(f"{path} is a '{raw.get('command')}' run, not a train run; pass a train run directory")
    raw.pop("command")
    cfg = typed(TrainConfig, saved_train_config(raw))
    ck = load_checkpoint(path)
    train = load_dataset(path / DATA / "train")
    test = load_dataset(path / DATA / "test")
    model = build_model(cfg.model, train.dim, train.attractor)
    try:
        model.to(torch.float64).load_state_dict({k: v.to(torch.float64) for k, v in ck.state.model.items()})
    except (RuntimeError, KeyError) as err:
        raise RunError(f"checkpoint of {path} does not match its config.yaml ({str(err).splitlines()[0]}); retrain") from None
    scale = ck.length_scale  # trained on positions x scale: back to the data's units
    if scale != 1.0:
        _unscale(model, scale)
    model.eval()
    metrics = json.loads((path / METRICS).read_text()) if (path / METRICS).is_file() else {}
    warm = None
    if ck.warm_start is not None and isinstance(model, ManifoldDS):
        import copy

        from geods_cli.dynamics.systems import FirstOrderDS

        warm = FirstOrderDS(copy.deepcopy(model.embedding), copy.deepcopy(model.stiffness), model.attractor.clone())
        try:
            warm.to(torch.float64).load_state_dict({k: v.to(torch.float64) for k, v in ck.warm_start.items()})
        except (RuntimeError, KeyError) as err:
            raise RunError(f"warm-start model in the checkpoint of {path} does not match its config.yaml "
                           f"({str(err).splitlines()[0]}); retrain") from None
        if scale != 1.0:
            _unscale(warm, scale)
        warm.eval()
    return LoadedRun(path, cfg, model, train, test, metrics, warm)


def timer() -> float:
    return time.perf_counter()
