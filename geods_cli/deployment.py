"""A trained system in the form it is meant to run (docs/design.md §2.6–2.7), built from its run.

* first order: the speed floor (:class:`~geods_cli.dynamics.deployed.SpeedFloor`), ρ = 0.02 unless
  told: the trained paths, never slower than ρ|K(x − x*)|;
* second order with a first-order model of the same task (:func:`first_order_reference`: its
  ``init_from`` run, or the first-order fit of its ``train.warm_start``): directional
  dissipation toward it (:class:`~geods_cli.dynamics.deployed.DirectionalDissipation`) with the
  settings of the LASA table's deployed column, each relative to the training data
  (:data:`DIRECTIONAL`): λ_dir = 20, the energy cap at 0.25 × the data's largest energy V, the
  descent budget κ = 1 × (that V / the reference's largest potential φ₁ on the data), the unit
  vector smoothed at ε = 0.1 × the data's median speed, and the pull gate at rest.

The data scales (:func:`data_energy`, :func:`data_potential`, :func:`data_speed`) are shared with
the LASA table (:mod:`geods_cli.lasa.deploy`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from geods_cli.data import stack

__all__ = ["DIRECTIONAL", "SPEED_FLOOR", "Reference", "data_energy", "data_potential", "data_speed", "directional_deployment",
           "first_order_reference", "speed_floored"]

SPEED_FLOOR = 0.02
"""ρ of the first-order deployed form (the LASA table's, ``conf/protocols/lasa.yaml``)."""

DIRECTIONAL = {"strength": 20.0, "energy_cap": 0.25, "descent_budget": 1.0, "speed_scale": 0.1,
               "gate_at_rest": 1.0, "gate_mode": "pull"}
"""The directional deployment's settings, as in ``conf/protocols/lasa.yaml``'s ``deploy`` (the cap, the
budget and ε relative to the training data)."""


def _data_max(quantity, model, data) -> float:
    """The largest value of ``quantity(model, x, ẋ)`` over the samples of the demonstrations ``data``."""
    x, v, _ = stack(data)
    with torch.no_grad():
        return float(quantity(model.to(torch.float64), torch.as_tensor(x), torch.as_tensor(v)).max())


def data_energy(model, data) -> float:
    """The largest energy V = ½|ẋ|²_G + ½(x − x*)ᵀK(x − x*) of the second-order ``model`` over the
    samples (x, ẋ) of the demonstrations ``data`` (a Dataset): the scale of the energy cap."""
    return _data_max(lambda m, x, v: m.energy(x, v), model, data)


def data_potential(model, data) -> float:
    """The largest potential φ = ½(x − x*)ᵀK(x − x*) of ``model`` over the positions of the
    demonstrations ``data`` (a Dataset): with :func:`data_energy`, the scale of the descent budget."""
    return _data_max(lambda m, x, v: m.potential(x), model, data)


def data_speed(data) -> float:
    """The median speed |ẋ| over the samples of the demonstrations ``data`` (a Dataset): the scale of
    the smoothing ε."""
    _, v, _ = stack(data)
    return float(np.median(np.linalg.norm(np.asarray(v), axis=-1)))


def speed_floored(system, floor: float = SPEED_FLOOR):
    """A first-order manifold system (a FirstOrderDS, e.g. trained or obstacle-deformed) with its
    speed floor; any other system as it is."""
    from geods_cli.dynamics.deployed import SpeedFloor
    from geods_cli.dynamics.systems import FirstOrderDS

    return SpeedFloor(system, floor) if isinstance(system, FirstOrderDS) else system


def directional_deployment(second, first, train, settings: dict | None = None):
    """``second`` (a second-order manifold system) steered toward ``first`` (a first-order one of
    the same task) by directional dissipation, its cap, budget and ε scaled by the training
    demonstrations ``train`` (a Dataset); ``settings`` overrides :data:`DIRECTIONAL`."""
    from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams

    s = {**DIRECTIONAL, **(settings or {})}
    energy = data_energy(second, train)
    params = DirectionalParams(
        strength=s["strength"], energy_cap=s["energy_cap"] * energy,
        descent_budget=s["descent_budget"] * energy / data_potential(first, train),
        speed_scale=s["speed_scale"] * data_speed(train), gate_at_rest=s["gate_at_rest"], gate_mode=s["gate_mode"])
    return DirectionalDissipation(second.to(torch.float64), first.to(torch.float64), params)


class Reference(NamedTuple):
    """A second-order run's first-order model and where it comes from."""

    model: Any   # FirstOrderDS, float64, eval mode
    source: str  # a train run directory, or "<run>:warm_start"


def first_order_reference(loaded, run: str | None = None) -> Reference | None:
    """The first-order model a second-order run is steered toward: the train run ``run`` when given,
    else the run's ``init_from`` run, else the first-order fit of its warm start
    (:attr:`geods_cli.runs.LoadedRun.warm_start`); None when there is none.

    Returns
    -------
    Reference or None

    Raises
    ------
    ConfigError
        If the named or ``init_from`` run is missing, or not a first-order run of the same dimension.
    """
    from pathlib import Path

    from geods_cli import runs
    from geods_cli.errors import ConfigError

    source = run or loaded.config.init_from
    if source:
        if not Path(source).is_dir():
            raise ConfigError(f"first-order run {source} (the reference of the second-order run {loaded.path}) does not "
                              "exist; pass the first-order train run it was started from")
        ref = runs.load_run(source)
        if ref.model.order != 1 or ref.model.dim != loaded.model.dim:
            raise ConfigError(f"run {source} must be a first-order run of dimension {loaded.model.dim} (got order "
                              f"{ref.model.order}, dimension {ref.model.dim}) to steer run {loaded.path}")
        return Reference(ref.model, str(ref.path))
    if loaded.warm_start is not None:
        return Reference(loaded.warm_start, f"{loaded.path}:warm_start")
    return None

