"""Name → constructor registry for the trainable systems.

Run directories store the model *config* (plain YAML), never pickled objects, and are rebuilt
through :func:`build_model`, so old runs keep loading after a refactor.
"""

from __future__ import annotations

from typing import Callable

import torch

from geods_cli.config import ModelConfig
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


def _psi(cfg: ModelConfig, dim: int) -> PsiMLP:
    return PsiMLP(dim, hidden=tuple(cfg.psi.hidden), activation=cfg.psi.activation, init=cfg.psi.init)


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


REGISTRY: dict[str, Callable[[ModelConfig, int, torch.Tensor], DynamicalSystem]] = {
    "first_order": _first,
    "second_order": _second,
    "euclideanizing_flow": _flow,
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
