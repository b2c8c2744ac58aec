"""A trained system in the form it is meant to run (docs/design.md §2.6–2.7): the one owner of the
deployed form, for every command that runs a trained model (evaluate's grid check, export,
obstacles, simulate, the LASA table's deployed columns).

:class:`DeploySpec` says what to add, each setting relative to the training data where it has a
scale; it is the ``deploy`` config group (``conf/deploy/``: ``default``, and ``robot``, the
authors' absolute robot values). :func:`deploy` builds the deployed form of a trained run,
:func:`deploy_field` that of any field with its reference (an obstacle-deformed one, say), in
torch (batches, float64) or numpy (one state or a batch: a control loop), by the same code:

* first order: the speed floor (:class:`~geods_cli.dynamics.deployed.SpeedFloor`): the trained
  paths, never slower than ρ|K(x − x*)|; then, where ``pull.weight`` > 0, the attractor pull
  (:class:`~geods_cli.dynamics.deployed.PulledToAttractor`);
* second order with a first-order model of the same task (:func:`first_order_reference`:
  ``deploy.reference``, else its ``init_from`` run, else the first-order fit of its
  ``train.warm_start``): directional dissipation toward it
  (:class:`~geods_cli.dynamics.deployed.DirectionalDissipation`) with the parameters of
  :func:`directional_params`: λ_dir as given, the energy cap and floor × the data's largest
  energy V (:func:`data_energy`), the descent budget κ × (that V / the reference's largest
  potential φ₁ on the data, :func:`data_potential`), the smoothing ε × the data's median speed
  (:func:`data_speed`); with no reference, the trained field, said in the returned form.

``form=none`` gives the trained field in every case.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from geods_cli.config import DeploySpec, DirectionalSpec
from geods_cli.data import stack
from geods_cli.dynamics.deployed import DirectionalDissipation, DirectionalParams, PulledToAttractor, SpeedFloor
from geods_cli.dynamics.systems import ManifoldField
from geods_cli.errors import ConfigError

__all__ = ["BACKENDS", "DeploySpec", "Deployed", "DirectionalSpec", "Reference", "data_energy", "data_potential",
           "data_speed", "deploy", "deploy_field", "directional_params", "first_order_reference"]

BACKENDS = ("torch", "numpy")


class Reference(NamedTuple):
    """A second-order run's first-order model and where it comes from."""

    model: Any   # FirstOrderDS, float64, eval mode
    source: str  # a train run directory, or "<run>:warm_start"


@dataclass(frozen=True)
class Deployed:
    """A deployed system and what it is."""

    system: Any                        # torch DynamicalSystem or a numpy callable, as the backend asked
    form: str                          # in words: "speed floor (rho 0.02)", ..., "none (...)"
    reference: Reference | None = None  # the first-order model a second order is steered toward

    @property
    def deployed(self) -> bool:
        return not self.form.startswith("none")


# --------------------------------------------------------------------------- the data's scales


def _data_max(quantity, model, data) -> float:
    """The largest value of ``quantity(model, x, ẋ)`` over the samples of the demonstrations ``data``."""
    x, v, _ = stack(data)
    if not isinstance(model, torch.nn.Module):  # a numpy field (NumpyDS)
        return float(np.max(quantity(model, np.asarray(x, dtype=np.float64), np.asarray(v, dtype=np.float64))))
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


def directional_params(spec: DirectionalSpec, second, first, train) -> DirectionalParams:
    """The absolute parameters of ``spec`` for the second-order ``second`` steered toward the
    first-order ``first``, both trained on the demonstrations ``train`` (a Dataset; needed only for
    the relative settings). ValueError naming the setting for a combination the term refuses."""
    relative = spec.energy_cap is not None or spec.energy_floor is not None or spec.descent_budget is not None
    energy = data_energy(second, train) if relative else None
    scale = lambda share, unit: None if share is None else float(share) * unit()  # noqa: E731
    return DirectionalParams(
        strength=spec.strength, eps=spec.clamp, reference_eps=spec.reference_clamp, in_metric=spec.in_metric,
        norm=spec.norm, energy_cap=scale(spec.energy_cap, lambda: energy),
        energy_floor=scale(spec.energy_floor, lambda: energy),
        descent_budget=scale(spec.descent_budget, lambda: energy / data_potential(first, train)),
        speed_scale=scale(spec.speed_scale, lambda: data_speed(train)), gate_at_rest=spec.gate_at_rest,
        gate_mode=spec.gate_mode)


# --------------------------------------------------------------------------- the reference


def first_order_reference(loaded, run: str | None = None) -> Reference | None:
    """The first-order model a second-order run is steered toward: the train run ``run`` when given,
    else the run's ``init_from`` run, else the first-order fit of its warm start
    (:attr:`geods_cli.runs.LoadedRun.warm_start`); None when there is none.

    Raises
    ------
    ConfigError
        If the named or ``init_from`` run is missing, or not a first-order run of the same dimension.
    """
    from geods_cli import runs

    source = run or loaded.config.init_from
    if source:
        if not Path(source).is_dir():
            raise ConfigError(f"first-order run {source} (the reference of the second-order run {loaded.path}) does not "
                              "exist; pass the first-order train run it was started from as deploy.reference=<run>")
        ref = runs.load_run(source)
        if ref.model.order != 1 or ref.model.dim != loaded.model.dim:
            raise ConfigError(f"run {source} must be a first-order run of dimension {loaded.model.dim} (got order "
                              f"{ref.model.order}, dimension {ref.model.dim}) to steer run {loaded.path}")
        return Reference(ref.model, str(ref.path))
    if loaded.warm_start is not None:
        return Reference(loaded.warm_start, f"{loaded.path}:warm_start")
    return None


# --------------------------------------------------------------------------- the builders


def _describe_first(spec: DeploySpec) -> str:
    pull = spec.pull.weight > 0
    return f"speed floor (rho {spec.speed_floor:g})" + (f" + pull (w {spec.pull.weight:g}, tau {spec.pull.tau:g})"
                                                         if pull else "")


def deploy_field(system, spec: DeploySpec, train=None, reference=None, backend: str = "torch",
                 source: str = "") -> Deployed:
    """The deployed form of ``system`` (a trained or query-time-modified field; torch, or for
    ``backend="numpy"`` a :class:`~geods_cli.dynamics.fast.NumpyDS`) under ``spec``; the terms are
    the same code in both backends (:mod:`geods_cli.dynamics.arrays`).

    A first order gets the speed floor (and the pull); a second order, when ``reference`` (its
    first-order model, in the same backend) is given and λ_dir > 0, directional dissipation toward
    it, the relative settings scaled by the training demonstrations ``train``; anything else runs
    as it is (the returned form says why). ``source`` names the reference in the form.

    Raises
    ------
    ConfigError
        One line naming the setting, where the term refuses the system.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"deploy backend must be one of {BACKENDS}, got {backend!r}")
    if spec.form == "none":
        return Deployed(system, "none (deploy.form=none)")
    order = int(system.order)
    if order == 1:
        if not isinstance(system, ManifoldField):
            return Deployed(system, f"none (a {type(system).__name__} has no speed floor)")
        out = SpeedFloor(system, spec.speed_floor)
        out = PulledToAttractor(out, spec.pull) if spec.pull.weight > 0 else out
        return Deployed(out, _describe_first(spec))
    d = spec.directional
    if reference is None:
        return Deployed(system, "none (no first-order model to steer toward: train with init_from or "
                                "train.warm_start, or pass deploy.reference=<first-order run>)")
    if not d.strength > 0:
        return Deployed(system, "none (deploy.directional.strength=0)")
    toward = f" toward {source}" if source else ""
    if not isinstance(system, ManifoldField) and not d.printed:
        return Deployed(system, f"none (a {type(system).__name__} is no manifold system; the deployed directional "
                                "term's options need its metric and energy)")
    if backend == "torch":
        system, reference = system.to(torch.float64), reference.to(torch.float64)
    try:
        params = directional_params(d, system, reference, train)
        out = DirectionalDissipation(system, reference, params)
    except ValueError as err:
        raise ConfigError(f"deploy.directional: {err}") from None
    return Deployed(out, f"directional dissipation (lambda {d.strength:g}{', printed' if d.printed else ''}){toward}")


def deploy(run, spec: DeploySpec = DeploySpec(), backend: str = "torch", kernels=None) -> Deployed:
    """The deployed form of the trained run ``run`` (a :class:`~geods_cli.runs.LoadedRun`) under
    ``spec``, in ``backend`` (``"torch"``: the float64 model; ``"numpy"``: its
    :class:`~geods_cli.dynamics.fast.NumpyDS`, deformed by the Gaussian ``kernels``
    ``[(centre, sigma, weight), ...]`` when given, like its reference).

    Raises
    ------
    ConfigError
        A named reference run that is missing or of the wrong kind, or a setting the term refuses.
    """
    from geods_cli.dynamics.fast import NumpyDS

    model = run.model.to(torch.float64)
    found = None
    if spec.form != "none" and model.order == 2 and spec.directional.strength > 0:
        found = first_order_reference(run, spec.reference)
    if backend == "numpy":
        try:
            system = NumpyDS.from_model(model).with_kernels(kernels or [])
            reference = None if found is None else NumpyDS.from_model(found.model).with_kernels(kernels or [])
        except TypeError as err:
            raise ConfigError(f"run {run.path} has no numpy form ({err})") from None
    else:
        if kernels:
            raise ConfigError("deploy: Gaussian kernels are applied by the numpy backend only; deform the torch field "
                              "first and call deploy_field")
        system, reference = model, None if found is None else found.model
    out = deploy_field(system, spec, run.train, reference, backend, "" if found is None else found.source)
    return Deployed(out.system, out.form, found if out.deployed and model.order == 2 else None)
