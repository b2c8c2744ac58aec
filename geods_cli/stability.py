"""A CONDOR-style global stability check: numbers in, numbers out.

Roll the system out from a regular grid of starts covering the data's bounding box enlarged by
``margin`` (0.3: the box grows by 30 % of its side, 15 % on each side) and count the starts whose
final state lies farther than ``tol`` × the data's extent from the attractor (a spurious attractor,
a limit cycle, a divergence or plain non-convergence within the horizon). The extent is the
largest side of the data's bounding box. Second-order systems start at rest. A rollout that
produces NaN/inf counts as a failure. Failures are split into *diverged* (non-finite, or ending
farther than one extent from the attractor: an integration blow-up or a true divergence) and the
rest (*stalled*: still on their way, or caught by a spurious attractor), so a table can tell slow
convergence from instability.

Speed. By default the starts are integrated in numpy with an error-controlled Dormand–Prince
5(4) pair, each with its own step, and a start leaves the batch once it has provably arrived: its
Lyapunov function (φ for the first order and its deployed forms, the energy V for the second
order, V + κφ₁ under directional dissipation with a descent budget κ) is at or below the level
whose sublevel set lies within 0.95 × the threshold of x*; the exact flow never leaves that set
(:func:`arrival_certificate`). Paths are recorded up to the arrival. On LASA this is 10-50× faster
than the fixed-step rollout to the horizon (``make bench``), and its verdicts are the continuous
system's: they match a fine RK4 reference (``tests/test_grid_check_speed.py``) where the fixed step
can be off for starts that arrive near the horizon.

Fixed-step integrators. ``method="fixed"`` keeps the evaluation's integrators (explicit Euler for order 1,
semi-implicit Euler for order 2); ``"rk4"`` integrates with classical Runge–Kutta; ``"exact"`` takes the
states from the model's exact solution (``model.flow(x0, times)``, the Euclideanizing Flow's:
its latent flow in closed form mapped back through Φ⁻¹), so what fails there is the system's own
failure, not a step's. The continuous-time systems
are globally asymptotically stable (V̇ = −ẋᵀDẋ for the second order), so a start whose Lyapunov
function grows is an integration artefact (semi-implicit Euler is not stable where ψ is steep and
K large for the step).

Reference: the evaluation of CONDOR (Pérez-Dattari & Kober, "Stable Motion Primitives via
Imitation and Contrastive Learning", IEEE T-RO 2023), which reports the fraction of such
unsuccessful rollouts on LASA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from geods_cli.dynamics.integrate import adaptive_rollout, fixed_rollout, rollout

__all__ = ["Certificate", "StabilityResult", "arrival_certificate", "grid_starts", "stability_check"]

ARRIVAL_RADIUS = 0.95  # an arrival: inside the sublevel set within 0.95 x the threshold of x* (room for the step's error)
FIXED = ("euler", "semi_implicit", "rk4")  # the fixed-step schemes (method="fixed": the evaluation's)


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of :func:`stability_check`.

    Attributes
    ----------
    n_starts, n_failed : int
        Grid starts, and those ending farther than the threshold (or non-finite).
    threshold : float
        ``tol × extent`` (data units).
    max_final_distance : float
        Largest final distance to the attractor (inf when a rollout blew up).
    starts : ndarray (S, d)
    final : ndarray (S, d)
        Final positions.
    n_diverged : int
        Failed starts that are non-finite or end farther than one extent from the attractor.
    settle_time : ndarray (S,)
        Time after which the recorded path stays within the threshold (inf for failed starts;
        resolution ``record_every × dt``).
    failed : ndarray (S,) of bool
    paths : ndarray (T, S, d)
        Recorded positions (every ``record_every``-th step).
    fixed_from : ndarray (S,)
        The adaptive check: the time (s) from which a start was finished at the fixed step, its
        error control out of steps (inf where it was not); inf everywhere for the other methods.
    """

    n_starts: int
    n_failed: int
    n_diverged: int
    threshold: float
    max_final_distance: float
    settle_time: np.ndarray
    starts: np.ndarray
    final: np.ndarray
    failed: np.ndarray
    paths: np.ndarray
    fixed_from: np.ndarray | None = None

    def as_metrics(self, prefix: str = "stability_") -> dict:
        return {
            f"{prefix}starts": int(self.n_starts),
            f"{prefix}failed": int(self.n_failed),
            f"{prefix}diverged": int(self.n_diverged),
            f"{prefix}threshold": float(self.threshold),
            f"{prefix}max_final_distance": float(self.max_final_distance),
            f"{prefix}median_settle_time": float(np.median(self.settle_time)),
            f"{prefix}max_settle_time": float(np.max(self.settle_time)),
        }


def grid_starts(lo: np.ndarray, hi: np.ndarray, n: int, margin: float = 0.3) -> np.ndarray:
    """``n**d`` starts on a regular lattice over [lo, hi] enlarged by ``margin`` of each side.

    Parameters
    ----------
    lo, hi : ndarray (d,)
        Bounding box of the data.
    n : int
        Points per axis.
    margin : float
        Relative enlargement of every side (0.3: 15 % added at each end).

    Returns
    -------
    ndarray (n**d, d)
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    pad = 0.5 * margin * (hi - lo)
    axes = [np.linspace(a, b, n) for a, b in zip(lo - pad, hi + pad)]
    mesh = np.meshgrid(*axes, indexing="xy")
    return np.stack([m.ravel() for m in mesh], -1)


@dataclass(frozen=True)
class Certificate:
    """A function L(x, v) (numpy, (n, d) → (n,); v None for order 1) that does not increase along the
    system's exact paths, and a level c with {L ≤ c} inside the ball |x − x*| ≤ ``radius``: a start
    whose L falls to c stays in that ball for ever."""

    function: object
    level: float
    radius: float
    what: str


def _numpy(fn):
    """A torch function of (B, d) tensors as a numpy one."""

    def call(*arrays):
        with torch.no_grad():
            out = fn(*(None if a is None else torch.from_numpy(np.ascontiguousarray(a)) for a in arrays))
        return np.asarray(out.detach().cpu().numpy(), dtype=np.float64)

    return call


def _lowest_stiffness(system) -> float:
    K = system.stiffness().detach().cpu().double().numpy()
    return float(np.linalg.eigvalsh(0.5 * (K + K.T)).min())


def _potential_certificate(model):
    """(what, L, λ) for the first-order forms whose strict Lyapunov function is the potential
    φ = ½(x − x*)ᵀK(x − x*) (λ: the smallest eigenvalue of K, φ ≥ ½λ|x − x*|²), or None."""
    from geods_cli.dynamics.deployed import PulledToAttractor, SpeedFloor
    from geods_cli.dynamics.systems import FirstOrderDS

    if type(model) is FirstOrderDS:
        # φ̇ = −(Kx̃)ᵀG⁻¹(Kx̃) ≤ 0
        return "potential", _numpy(lambda x, v: model.potential(x)), _lowest_stiffness(model)
    if type(model) is SpeedFloor:  # a positive factor on the field: the same orbits, φ̇ = s ∇φᵀf ≤ 0
        return _potential_certificate(model.base)
    if type(model) is PulledToAttractor and float(model.params.weight) >= 0:
        # adds −w e^{−τ|x̃|²} x̃ to ẋ: φ̇ gains −w e^{−τ|x̃|²} x̃ᵀKx̃ ≤ 0 (same x* as its base)
        return _potential_certificate(model.base)
    return None


def _closed_form(model, fast: bool):
    """``model``'s numpy closed forms (:class:`~geods_cli.dynamics.fast.NumpyDS`: V, φ with one ∇ψ
    sweep) where ``fast`` and it has them, else None (the caller goes through torch)."""
    from geods_cli.dynamics.fast import NumpyDS, numpy_face

    face = numpy_face(model) if fast else None
    return face if isinstance(face, NumpyDS) else None


def arrival_certificate(model, radius: float, fast: bool = True) -> Certificate | None:
    """The sublevel set that proves an arrival permanent for ``model``'s exact flow, or None.

    * First order ẋ = −G⁻¹K(x − x*) (:class:`~geods_cli.dynamics.systems.FirstOrderDS`), under a
      speed floor and/or an attractor pull (w ≥ 0): L = φ = ½(x − x*)ᵀK(x − x*), never rising; φ ≥
      ½λ_min(K)|x − x*|², so {φ ≤ ½λ_min(K) r²} lies in the ball of radius r.
    * Second order with Theorem-1 damping (``damping_mode="riemannian"``): L = V = ½|ẋ|²_G + φ,
      V̇ = −ẋᵀDẋ ≤ 0, V ≥ φ: the same level.
    * Its directional dissipation with a descent budget κ (toward a first-order reference with
      stiffness K₁ and the same x*): L = W = V + κφ₁, which the budget keeps from rising
      (:class:`~geods_cli.dynamics.deployed.DirectionalDissipation`); W ≥ ½(λ_min(K) + κλ_min(K₁))|x − x*|².

    Other systems (the Euclideanizing Flow, the ``euclidean`` damping, a directional term without
    budget, hand-made fields) have none here: their starts run to the horizon. ``fast``: V is
    evaluated by the numpy closed forms where the model has them (as the field is, ``stability_check``).
    """
    from geods_cli.dynamics.deployed import DirectionalDissipation
    from geods_cli.dynamics.systems import FirstOrderDS, SecondOrderDS

    r2 = float(radius) ** 2
    first = _potential_certificate(model)
    if first is not None:
        what, fn, lam = first
        return Certificate(fn, 0.5 * lam * r2, float(radius), what)
    if type(model) is SecondOrderDS and model.damping_mode == "riemannian":
        face = _closed_form(model, fast)
        energy = face.energy if face is not None else _numpy(model.energy)
        return Certificate(energy, 0.5 * _lowest_stiffness(model) * r2, float(radius), "energy V")
    if type(model) is DirectionalDissipation:
        base, ref, kappa = model.base, model.reference, model.params.descent_budget
        if (kappa is not None and type(base) is SecondOrderDS and base.damping_mode == "riemannian"
                and type(ref) is FirstOrderDS and float(kappa) > 0):
            k = float(kappa)
            face, ref_face = _closed_form(base, fast), _closed_form(ref, fast)
            energy = face.energy if face is not None else _numpy(base.energy)
            phi1 = ref_face.potential if ref_face is not None else _numpy(ref.potential)

            def fn(x, v):  # W = V + κφ₁
                return energy(x, v) + k * phi1(x)
            level = 0.5 * (_lowest_stiffness(base) + k * _lowest_stiffness(ref)) * r2
            return Certificate(fn, level, float(radius), "V + kappa phi1")
    return None


def _numpy_field(system, order: int, fast: bool = True):
    """``system`` as a function of (n, d) float64 arrays: its numpy form where it has one
    (:func:`geods_cli.dynamics.deployed.numpy_field`: the same terms around the numpy closed forms
    of its trained fields), else the torch system called through tensors."""
    from geods_cli.dynamics.deployed import numpy_field

    face = numpy_field(system) if fast else None
    if face is not None:
        return face
    call = _numpy(system)
    return (lambda x: call(x)) if order == 1 else (lambda x, v: call(x, v))


def _torch_rollout_field(model, fast: bool):
    """The field the torch fixed-step rollout calls: ``model``'s numpy form facing torch
    (:func:`geods_cli.dynamics.deployed.numpy_twin`) where it has one and ``fast``, else ``model``."""
    from geods_cli.dynamics.deployed import numpy_twin

    return (numpy_twin(model) if fast else None) or model


def _finish_fixed(field, order, out, left, dt, horizon, record_every, arrived):
    """The starts ``left`` of an adaptive rollout ``out`` rolled on from where they stopped with the
    evaluation's fixed-step scheme, recorded on the same times; returns (out, paths, final)."""
    from dataclasses import replace

    t0 = float(out.stop_time[left].min())
    k0 = int(np.floor(t0 / dt))
    rest = fixed_rollout(field, out.final_x[left], None if order == 1 else out.final_v[left], order=order, dt=dt,
                         steps=int(round(horizon / dt)) - k0, method="euler" if order == 1 else "semi_implicit",
                         record_every=1, arrived=arrived)
    paths = out.x.copy()
    rec_t = k0 * dt + rest.t  # the fixed steps' times (the starts resume at t0 ≈ k0 dt)
    for j, col in enumerate(np.flatnonzero(left)):
        later = out.t > out.stop_time[col]
        idx = np.clip(np.searchsorted(rec_t, out.t[later] - 1e-9), 0, len(rec_t) - 1)
        paths[later, col] = rest.x[idx, j]
    final = out.final_x.copy()
    final[left] = rest.final_x
    arrived_all = out.arrived.copy()
    arrived_all[left] = rest.arrived
    return replace(out, arrived=arrived_all), paths, final


def stability_check(
    model,
    points: np.ndarray,
    attractor: np.ndarray | None = None,
    *,
    grid: int = 10,
    margin: float = 0.3,
    tol: float = 0.01,
    horizon: float = 60.0,
    dt: float = 0.01,
    record_every: int = 10,
    method: str | None = None,
    fast: bool = True,
    starts: np.ndarray | None = None,
    early_exit: bool = True,
    accuracy: float = 1e-4,
) -> StabilityResult:
    """Count grid starts that do not reach the attractor.

    Parameters
    ----------
    model : DynamicalSystem or callable with ``order`` and ``attractor``
        f(x) → ẋ (order 1) or f(x, v) → ẍ (order 2) on (B, d) float64 tensors.
    points : ndarray (N, d)
        The data (e.g. all demonstration positions): its bounding box and extent.
    attractor : ndarray (d,), optional
        Defaults to ``model.attractor``.
    grid, margin, tol, horizon
        See the module docstring.
    dt : float
        The step of the fixed-step methods; the recorded paths are ``record_every × dt`` apart
        (and the adaptive integrator's first step is dt).
    record_every : int
        Stride of the recorded paths (figures, settling times).
    method : {None, "adaptive", "fixed", "euler", "semi_implicit", "rk4", "exact"}
        None / ``"adaptive"``: Dormand–Prince 5(4) with a step per start under a local error
        tolerance (``accuracy`` × the threshold on every component of the state, plus 1e-8 of its
        size): the continuous system's verdicts, not a step's. ``"fixed"``: the evaluation's
        integrators at ``dt`` (explicit Euler for order 1, semi-implicit Euler for order 2), as
        the check ran before; ``"euler"``, ``"semi_implicit"``, ``"rk4"`` name the scheme;
        ``"exact"``: the model's closed-form solution at the record times (a model with ``flow``).
    fast : bool
        Evaluate the field with the batched numpy closed forms
        (:func:`geods_cli.dynamics.deployed.numpy_twin`) when the model has them (plain manifold
        systems, their deployed forms, the Euclideanizing Flow); other models use torch. The field
        values agree with torch to 1e-11. Under directional dissipation the rollouts are
        sensitive to rounding (the unit vectors switch direction near x* and along f₁'s ridges),
        so final states can differ between the two paths.
    starts : ndarray (S, d), optional
        Roll out from these starts instead of the grid (e.g. a grid's failed starts again, to a
        longer horizon: :mod:`geods_cli.lasa.followup`); the threshold still comes from
        ``points``.
    early_exit : bool
        Take a start out of the rollout once it has provably arrived: its Lyapunov function has
        fallen to the level whose sublevel set lies within 0.95 × the threshold of x*
        (:func:`arrival_certificate`; the exact flow cannot leave that set, so the verdict at the
        horizon is already known: reached). Its ``final`` state is then the state at arrival
        (closer than 0.95 × the threshold), its path is recorded up to there and NaN after. Systems with
        no certificate run to the horizon. False with a fixed-step method: the torch rollout of
        :func:`~geods_cli.dynamics.integrate.rollout`, every start to the horizon (the check as it
        was, kept for comparison: ``make bench``).
    accuracy : float
        The adaptive integrator's absolute tolerance as a share of the threshold.

    Returns
    -------
    StabilityResult
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, np.asarray(points).shape[-1])
    lo, hi = pts.min(0), pts.max(0)
    extent = float((hi - lo).max())
    threshold = tol * extent
    if attractor is None:
        attractor = np.asarray(torch.as_tensor(model.attractor, dtype=torch.float64))
    att = np.asarray(attractor, dtype=np.float64).reshape(-1)
    if starts is None:
        starts = grid_starts(lo, hi, grid, margin)
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, pts.shape[-1])
    method = "adaptive" if method is None else method
    if method == "fixed":
        method = "euler" if model.order == 1 else "semi_implicit"
    if method not in (*FIXED, "adaptive", "exact"):
        raise ValueError(f"stability_check: unknown method {method!r}; choose adaptive, fixed, {', '.join(FIXED)} "
                         f"or exact")
    if isinstance(model, torch.nn.Module):
        model = model.to(torch.float64).eval()
    steps = int(round(horizon / dt))
    arrived = None
    fixed_from = np.full(len(starts), np.inf)
    if early_exit and method != "exact":
        cert = arrival_certificate(model, ARRIVAL_RADIUS * threshold, fast)
        if cert is not None:
            inner = cert.radius ** 2

            def inside_certified_level(x, v):
                hit = ((x - att) ** 2).sum(-1) <= inner
                if hit.any():
                    hit[hit] = cert.function(x[hit], None if v is None else v[hit]) <= cert.level
                return hit

            arrived = inside_certified_level

    if method == "exact":
        from geods_cli.dynamics.flows import EuclideanizingFlow

        if not isinstance(model, EuclideanizingFlow):
            raise ValueError(f"stability_check: method='exact' needs a model with a closed-form flow "
                             f"(the Euclideanizing Flow), not {type(model).__name__}")
        times = [i * dt for i in range(steps + 1) if i % record_every == 0 or i == steps]
        with np.errstate(all="ignore"):
            paths = model.flow(torch.as_tensor(starts), times).numpy()
        final = paths[-1]
    elif method in FIXED and not early_exit:
        with np.errstate(all="ignore"):
            out = rollout(_torch_rollout_field(model, fast), torch.as_tensor(starts), dt=dt, steps=steps, method=method,
                          record_every=record_every)
        paths = out.x.numpy()
        final = paths[-1]
    elif method in FIXED:
        out = fixed_rollout(_numpy_field(model, model.order, fast), starts, order=model.order, dt=dt, steps=steps,
                            method=method, record_every=record_every, arrived=arrived)
        paths, final = out.x, out.final_x
    else:
        record = np.asarray([i * dt for i in range(steps + 1) if i % record_every == 0 or i == steps])
        record[-1] = float(horizon)
        field = _numpy_field(model, model.order, fast)
        out = adaptive_rollout(field, starts, order=model.order, horizon=horizon, record=record,
                               atol=accuracy * threshold, h0=dt, arrived=arrived, max_steps=max(1000, steps // 2))
        paths, final = out.x, out.final_x
        left = (out.stop_time < horizon) & ~out.arrived & ~out.blew_up
        fixed_from = np.where(left, out.stop_time, np.inf)
        if left.any():  # out of steps (a field too rough for the error control): the rest at the fixed step
            out, paths, final = _finish_fixed(field, model.order, out, left, dt, horizon, record_every, arrived)
    dist = np.linalg.norm(final - att, axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    failed = ~(dist <= threshold)
    diverged = ~(dist <= extent)
    d_path = np.linalg.norm(paths - att, axis=-1)
    recorded = np.ones(paths.shape[:2], bool)
    if method != "exact" and (method not in FIXED or early_exit):  # NaN past an arrival or a stop
        stopped = ~np.isfinite(paths).all(-1)
        recorded = ~(np.cumsum(stopped, axis=0) > 0) | ~(out.arrived | out.blew_up)[None]
    outside = ~(d_path <= threshold) & recorded  # (T, S), NaN counts as outside
    last_out = np.where(outside.any(0), len(paths) - 1 - np.argmax(outside[::-1], axis=0), -1)
    settle = (last_out + 1) * record_every * dt
    settle = np.where(failed, np.inf, settle)
    return StabilityResult(
        n_starts=len(starts), n_failed=int(failed.sum()), n_diverged=int(diverged.sum()), threshold=threshold,
        max_final_distance=float(dist.max()), settle_time=settle, starts=starts, final=final, failed=failed, paths=paths,
        fixed_from=fixed_from,
    )
