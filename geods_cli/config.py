"""Typed configuration: the only place where Hydra/OmegaConf objects become Python objects.

Each command's resolved config is validated against a dataclass schema here (unknown keys and
wrong types become one-line :class:`~geods_cli.errors.ConfigError` messages); below this module
no code sees a ``DictConfig``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Optional

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from geods_cli.errors import ConfigError


@dataclass
class PsiConfig:
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    init: str = "default"


@dataclass
class SPDConfig:
    structure: str = "full"        # spherical | diagonal | full | eigen
    init: Optional[float] = 1.0    # the start init·I (null: the model's default)
    init_mode: str = "fixed"       # fixed: init·I | random: the authors' draw, eigenvalues init·e^u, u ~ U(0, 1) |
                                   # descent (K only): where the demonstrations descend ½x̃ᵀKx̃, det K = init^d
    learnable: bool = True


@dataclass
class ModelConfig:
    kind: str = "second_order"
    psi: PsiConfig = field(default_factory=PsiConfig)
    stiffness: SPDConfig = field(default_factory=SPDConfig)
    damping: SPDConfig = field(default_factory=lambda: SPDConfig(init=None))
    damping_mode: str = "riemannian"
    # Euclideanizing-flow baseline (model=euclideanizing_flow); ignored by the manifold models
    variant: str = "paper"
    n_layers: int = 10
    n_features: int = 200
    lengthscale: float = 1.5


@dataclass
class TrainSettings:
    lr: float = 1e-2
    weight_decay: float = 1e-6
    max_epochs: int = 5000
    tol: float = 1e-10
    tol_patience: int = 5
    plateau_factor: float = 0.5
    plateau_patience: int = 200
    plateau_threshold: float = 1e-3
    dtype: str = "float32"
    checkpoint_every: int = 500
    divergence_factor: float = 1e6
    grad_clip: Optional[float] = None
    threads: Optional[int] = None
    loss: str = "mse"
    keep_best: bool = False  # return the lowest-training-loss iterate instead of the last (see training.py)


@dataclass
class DataConfig:
    root: str = "datasets"
    n_points: int = 1000
    n_train: int = 4
    split_seed: Optional[int] = None
    split_index: Optional[int] = None  # the k-th of the C(n, n_train) train sets (lexicographic) instead of the seeded split
    dataset_seed: Optional[int] = None
    dt: Optional[float] = None
    settle_tail: float = 0.0


@dataclass
class TrainConfig:
    dataset: str = "arm2_demo1"
    seed: int = 0
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainSettings = field(default_factory=TrainSettings)
    init_from: Optional[str] = None
    resume: Optional[str] = None
    run_dir: Optional[str] = None
    name: str = ""

    @property
    def split_seed(self) -> int:
        return self.seed if self.data.split_seed is None else self.data.split_seed

    @property
    def dataset_seed(self) -> int:
        return self.seed if self.data.dataset_seed is None else self.data.dataset_seed


@dataclass
class EvalSettings:
    convention: str = "paper_code"
    dt: float = 0.01
    horizon: float = 20.0
    substeps: int = 1  # integrator steps per rollout sample (dt / substeps each; the path is still sampled every dt)
    figures: bool = True
    grid: int = 25
    speed_floor: Optional[float] = None  # first order: evaluate SpeedFloor(model, rho) (same paths, never slower than rho|K(x - x*)|)


@dataclass
class EvaluateConfig:
    run: str = "???"
    eval: EvalSettings = field(default_factory=EvalSettings)
    run_dir: Optional[str] = None
    name: str = ""


@dataclass
class GenerateConfig:
    dataset: str = "arm2_reference"
    seed: int = 0
    root: str = "datasets"
    overwrite: bool = False


CONVENTIONS = ("paper_code", "paper_text")
MODEL_KINDS = ("first_order", "second_order", "euclideanizing_flow")
SPD_STRUCTURES = ("spherical", "diagonal", "full", "eigen")
SPD_INIT_MODES = ("fixed", "random", "descent")


def _one_line(err: Exception) -> str:
    msg = str(err).strip().splitlines()
    head = msg[0] if msg else type(err).__name__
    key = next((ln.split(":", 1)[1].strip() for ln in msg if ln.strip().startswith("full_key:")), "")
    return f"{head} (key: {key})" if key and key not in head else head


def typed(schema: type, cfg: DictConfig | dict) -> Any:
    """Validate ``cfg`` against dataclass ``schema`` and return an instance of it.

    Raises
    ------
    ConfigError
        For an unknown key, a wrong type or a missing mandatory value, in one line.
    """
    try:
        base = OmegaConf.structured(schema)
        merged = OmegaConf.merge(base, cfg)
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        raise ConfigError(f"invalid configuration: {_one_line(err)}; see conf/ for the valid keys and types") from None
    _check_choices(obj)
    return obj


def _check_choices(obj: Any) -> None:
    if isinstance(obj, (TrainConfig,)):
        if obj.model.kind not in MODEL_KINDS:
            raise ConfigError(f"unknown model.kind {obj.model.kind!r}; choose one of {MODEL_KINDS}")
        if obj.train.dtype not in ("float32", "float64"):
            raise ConfigError(f"train.dtype must be float32 or float64, got {obj.train.dtype!r}")
        for part in ("stiffness", "damping"):
            spd = getattr(obj.model, part)
            if spd.structure not in SPD_STRUCTURES:
                raise ConfigError(f"unknown model.{part}.structure {spd.structure!r}; choose one of {SPD_STRUCTURES}")
            if spd.init_mode not in SPD_INIT_MODES:
                raise ConfigError(f"unknown model.{part}.init_mode {spd.init_mode!r}; choose one of {SPD_INIT_MODES}")
            if part == "damping" and spd.init_mode == "descent":
                raise ConfigError("model.damping.init_mode=descent is for the stiffness only (D follows K: 2√K); "
                                  "use fixed or random")
            if spd.init is not None and not spd.init > 0:
                raise ConfigError(f"model.{part}.init must be > 0 (or null), got {spd.init}")
        if obj.train.max_epochs < 0:
            raise ConfigError("train.max_epochs must be >= 0")
    if isinstance(obj, EvaluateConfig) and obj.eval.convention not in CONVENTIONS:
        raise ConfigError(f"unknown eval.convention {obj.eval.convention!r}; choose one of {CONVENTIONS}")


def to_dict(obj: Any) -> dict:
    """A typed config back to a plain dict (for config.yaml)."""
    return asdict(obj)
