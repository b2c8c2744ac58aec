"""Name → constructor registry for the trainable systems, and where their training starts.

Run directories store the model *config* (plain YAML), never pickled objects, and are rebuilt
through :func:`build_model`, so old runs keep loading after a refactor.

The start of a training (:data:`START_KINDS`, ``start=`` of ``geods train``; :func:`resolve_start`)
is one of

* ``fresh``: the model as built (K = init·I or the authors' random draw, D = 2√K);
* ``descent``: K where the training demonstrations descend its potential (:func:`descent_start`);
* ``from_run``: ψ and K of a trained first-order run (``init_from``, :func:`start_from`);
* ``warm_start``: a second order whose ψ and K first fit the first-order flow in the same run
  (:func:`warm_start`), the paper's incremental learning.

Whatever changes K, a second order's D follows it by :func:`critically_damp`, the one rule.
"""

from __future__ import annotations

from typing import Callable, Literal

import torch

from geods_cli.config import DAMPED, ModelConfig
from geods_cli.dynamics.spd import SPDMatrix, random_spd, spd_sqrt
from geods_cli.dynamics.systems import DynamicalSystem, FirstOrderDS, SecondOrderDS
from geods_cli.errors import ConfigError
from geods_cli.geometry.mlp import PsiMLP


_DRAW_OFFSET = {"stiffness": 1, "damping": 2}


def _spd(dim: int, cfg, default: torch.Tensor | float, part: str = "stiffness") -> SPDMatrix:
    """K or D from its config. ``init_mode: random`` draws the authors' start (``random_spd``, scale
    ``init``, 1 when null) from a generator of its own, seeded by the run's seed, so ψ's
    initialisation is the same in both modes."""
    if cfg.init_mode == "random":
        scale = 1.0 if cfg.init is None else float(cfg.init)
        gen = torch.Generator().manual_seed((torch.initial_seed() + _DRAW_OFFSET[part]) % 2**63)
        init = random_spd(dim, scale, gen)
    else:
        init = default if cfg.init is None else cfg.init
    return SPDMatrix(dim, cfg.structure, init, cfg.learnable)


def critical_damping(stiffness: SPDMatrix, dtype: torch.dtype) -> torch.Tensor:
    """D = 2√K, the critically damped start in flat space (unit mass)."""
    with torch.no_grad():
        return (2.0 * spd_sqrt(stiffness().double())).to(dtype)


def damping_config(model_cfg):
    """The damping config (``model.damping``) of a second order's model config, None for the others."""
    return model_cfg.damping if isinstance(model_cfg, DAMPED) else None


def critically_damp(model, damping) -> None:
    """A second-order ``model`` whose damping config ``damping`` asks for the default start
    (``init`` null, ``init_mode: fixed``) gets D = 2√K of its current K, in place, with D's
    configured structure and learnability; any other D (an explicit ``init``, the authors' random
    draw), a first-order model and ``damping`` None are left as they are."""
    if model.order != 2 or not isinstance(model, SecondOrderDS) or damping is None:
        return
    if damping.init is not None or damping.init_mode != "fixed":
        return
    dtype = next(model.parameters()).dtype
    fresh = SPDMatrix(model.dim, damping.structure, critical_damping(model.stiffness, dtype), damping.learnable)
    model.damping.load_state_dict(fresh.state_dict())


StartKind = Literal["fresh", "descent", "from_run", "warm_start"]
START_KINDS: tuple[str, ...] = ("fresh", "descent", "from_run", "warm_start")


def resolve_start(cfg) -> str:
    """The start a training ``cfg`` (a TrainConfig) runs: ``cfg.start``, or with ``start=auto`` the
    one its other settings select (``init_from`` → from_run; a second order with
    ``train.warm_start`` → warm_start; ``model.stiffness.init_mode=descent`` → descent; else fresh).

    Raises
    ------
    ConfigError
        One line for a start the model or the settings cannot take.
    """
    kind, manifold = cfg.start, cfg.model.kind in ("first_order", "second_order")
    if kind == "auto":
        if cfg.init_from:
            return "from_run"
        if cfg.model.kind == "second_order" and cfg.train.warm_start:
            return "warm_start"
        return "descent" if manifold and cfg.model.stiffness.init_mode == "descent" else "fresh"
    if kind == "from_run" and not cfg.init_from:
        raise ConfigError("start=from_run needs init_from=<a first-order train run>")
    if kind != "from_run" and cfg.init_from:
        raise ConfigError(f"init_from is a start from a run: drop init_from or use start=from_run (got start={kind})")
    if kind == "warm_start" and cfg.model.kind != "second_order":
        raise ConfigError(f"start=warm_start fits a first order before the second: it needs model=second_order, "
                          f"got model={cfg.model.kind}")
    if kind in ("descent", "from_run") and not manifold:
        raise ConfigError(f"start={kind} needs a manifold model (first_order, second_order), got model={cfg.model.kind}")
    return kind


def descent_start(model, x: torch.Tensor, v: torch.Tensor, stiffness, damping) -> None:
    """``start=descent``: K (in place) where the demonstrations (positions ``x``, velocities ``v``,
    training units) descend its potential (:func:`geods_cli.dynamics.spd.descent_spd`,
    det K = init^d, init 1 when null); D follows (:func:`critically_damp`)."""
    from geods_cli.dynamics.spd import descent_spd

    dtype = next(model.parameters()).dtype
    scale = 1.0 if stiffness.init is None else float(stiffness.init)
    k = descent_spd(x - model.attractor.to(torch.float64), v, scale)
    model.stiffness.load_state_dict(SPDMatrix(model.dim, stiffness.structure, k.to(dtype), stiffness.learnable).state_dict())
    critically_damp(model, damping)


def start_from(model, source, name: str, damping, scale: float = 1.0) -> None:
    """``start=from_run``: ψ and K (in place) of the trained first-order model ``source`` (in the
    data's units, as :func:`geods_cli.runs.load_run` gives it; modified) of the run ``name``, ψ
    mapped to ``model``'s training units (positions × ``scale``: ψ(x) ← ψ(x/scale)·scale, exactly,
    :meth:`~geods_cli.geometry.mlp.PsiMLP.rescale`); D follows (:func:`critically_damp`).

    Raises
    ------
    ConfigError
        A source of another dimension, kind or architecture.
    """
    if source.dim != model.dim:
        raise ConfigError(f"init_from run {name} has dimension {source.dim}, the dataset {model.dim}; use a run "
                          "trained on this dataset")
    if not (isinstance(source, FirstOrderDS) and isinstance(model, (FirstOrderDS, SecondOrderDS))):
        raise ConfigError("init_from needs manifold models on both sides (a first_order run, a first_order or "
                          "second_order model)")
    if scale != 1.0:
        source.embedding.rescale(1.0 / scale)
    try:
        dtype = next(model.parameters()).dtype
        model.embedding.load_state_dict({k: v.to(dtype) for k, v in source.embedding.state_dict().items()})
        model.stiffness.load_state_dict({k: v.to(dtype) for k, v in source.stiffness.state_dict().items()})
    except RuntimeError as err:
        raise ConfigError(f"init_from run {name} has another psi/stiffness architecture "
                          f"({str(err).splitlines()[0][:80]}); use the same model.psi and model.stiffness settings") from None
    critically_damp(model, damping)


def warm_start(model, fit: Callable[[DynamicalSystem], object], damping):
    """``start=warm_start``: fit (``fit(first)``, returning its history) the first-order gradient flow
    that shares the second-order ``model``'s ψ and K, then let D follow (:func:`critically_damp`).
    Returns the history and the first-order model (its ψ and K those ``model`` starts from)."""
    first = FirstOrderDS(model.embedding, model.stiffness, model.attractor)  # shares ψ and K with `model`
    history = fit(first)
    critically_damp(model, damping)
    return history, first


#: Rana et al. (2020)'s optimiser for their Euclideanizing Flows (``model.variant=rana``): Adam lr 1e-4,
#: SmoothL1 on velocities, gradient norm clipped at 1 (and the data box normalised to [-0.5, 0.5]).
RANA_SETTINGS = {"lr": 1e-4, "loss": "smooth_l1", "grad_clip": 1.0}


def prepare(model, settings, data):
    """The training settings ``model`` trains under, after it has taken what it needs from its
    training data ``data`` (:class:`~geods_cli.training.TrainData`). Only the Rana variant of the
    Euclideanizing Flow has its own: it normalises the data's bounding box to [-0.5, 0.5] inside the
    module (so it still takes and returns data units) and trains with :data:`RANA_SETTINGS`,
    whatever ``train=`` says. Every other model trains under ``settings`` as given."""
    from dataclasses import replace

    from geods_cli.dynamics.flows import EuclideanizingFlow, box_normalisation

    if type(model) is not EuclideanizingFlow or model.variant != "rana":
        return settings
    offset, scale = box_normalisation(data.x)
    model.set_normalisation(offset, scale)
    return replace(settings, **RANA_SETTINGS)


def _psi(cfg: ModelConfig, dim: int) -> PsiMLP:
    return PsiMLP(dim, hidden=tuple(cfg.psi.hidden), activation=cfg.psi.activation, init=cfg.psi.init,
                  n_out=cfg.psi.n_out)


def _first(cfg: ModelConfig, dim: int, attractor: torch.Tensor) -> DynamicalSystem:
    return FirstOrderDS(_psi(cfg, dim), _spd(dim, cfg.stiffness, 1.0), attractor)


def _second(cfg: ModelConfig, dim: int, attractor: torch.Tensor) -> DynamicalSystem:
    stiffness = _spd(dim, cfg.stiffness, 1.0)
    damping = _spd(dim, cfg.damping, critical_damping(stiffness, torch.get_default_dtype()), "damping")
    return SecondOrderDS(_psi(cfg, dim), stiffness, damping, attractor, damping_mode=cfg.damping_mode)


def _flow(cfg: ModelConfig, dim: int, attractor: torch.Tensor) -> DynamicalSystem:
    from geods_cli.dynamics.flows import EuclideanizingFlow

    return EuclideanizingFlow(
        dim,
        n_layers=cfg.n_layers,
        n_features=cfg.n_features,
        lengthscale=cfg.lengthscale,
        variant=cfg.variant,
        attractor=attractor,
    )


def _latent(cfg: ModelConfig, dim: int, attractor: torch.Tensor) -> DynamicalSystem:
    """The manifold DS in the coordinates of a coupling chain (geods_cli.dynamics.latent)."""
    from geods_cli.dynamics.latent import LatentCoordinates, LatentFirstOrderDS, LatentSecondOrderDS

    coords = LatentCoordinates(dim, cfg.n_layers, cfg.n_features, cfg.lengthscale)
    stiffness = _spd(dim, cfg.stiffness, 1.0)
    if cfg.kind == "latent_first_order":
        return LatentFirstOrderDS(coords, _psi(cfg, dim), stiffness, attractor)
    damping = _spd(dim, cfg.damping, critical_damping(stiffness, torch.get_default_dtype()), "damping")
    return LatentSecondOrderDS(coords, _psi(cfg, dim), stiffness, damping, attractor, damping_mode=cfg.damping_mode)


REGISTRY: dict[str, Callable[[ModelConfig, int, torch.Tensor], DynamicalSystem]] = {
    "first_order": _first,
    "second_order": _second,
    "euclideanizing_flow": _flow,
    "latent_first_order": _latent,
    "latent_second_order": _latent,
}


def build_model(cfg: ModelConfig, dim: int, attractor=None) -> DynamicalSystem:
    """Construct an untrained system of ``cfg.kind`` for data of dimension ``dim``."""
    if cfg.kind not in REGISTRY:
        raise ConfigError(f"unknown model kind {cfg.kind!r}; choose one of {sorted(REGISTRY)}")
    att = torch.zeros(dim) if attractor is None else torch.as_tensor(attractor, dtype=torch.get_default_dtype())
    try:
        return REGISTRY[cfg.kind](cfg, dim, att)
    except ValueError as err:
        raise ConfigError(f"invalid model configuration: {err}") from None
