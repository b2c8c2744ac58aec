"""Kernel deformations of a graph embedding: obstacles, velocity gates and the bump (docs/design.md §2).

Every object here is an :class:`~geods_cli.geometry.embedding.Embedding`, so a deformed
manifold is assembled from the core's combinators and its metric and Christoffel terms come
from :mod:`geods_cli.geometry.closed_form` unchanged:

* direct deformation (the paper's method)    ψ̂ = ψ + Σ_i η_i k(x, x̄_i)
  → ``SumEmbedding(psi, ChartKernels(...))``
* classical method (ambient obstacle metric) H = I + ∇k∇kᵀ on y = Ψ(x), ȳ_i = Ψ(x̄_i); it is
  the pullback of one more graph component f_{n+1}(x) = Σ_i η_i k(Ψ(x), ȳ_i)
  → ``StackEmbedding(psi, AmbientKernels(psi, ...))``
* velocity-dependent deformation             η_i(x, ẋ) = η_i S_τ(cos∠(ẋ, x̄_i − x) − cos θ_ref)
  → ``VelocityGatedKernels(kernels, ...)`` (the gate is a constant for the derivatives)
* bump (flat space away from the data)       ψ_b = α(x) ψ(x) → ``BumpedEmbedding(psi, data, ...)``

Conventions (as in :mod:`geods_cli.geometry.embedding`): x, v have shape ``(B, d)``; the ``N``
kernel centres x̄_i have shape ``(N, d)``; the weights η have shape ``(N, n)`` (one column per
graph component the kernels add to; a vector of N weights means n = 1). Every kernel is radial:
k_i(x) = h_i(q_i(x)) with a *profile* h_i of the squared distance q_i (chart: q_i = |x − x̄_i|²;
ambient: q_i = |Ψ(x) − ȳ_i|²). With the jet of q_i (value, ∇q_i, vᵀ∇²q_i v) the chain rule gives

    ∇k_i = h_i'(q_i) ∇q_i,        vᵀ∇²k_i v = h_i''(q_i) (∇q_i·v)² + h_i'(q_i) vᵀ∇²q_i v,

which is all a jet needs (no Hessian is formed).

Profiles (of q = ρ², ρ the distance to the centre):

* :class:`GaussianProfile`  h = exp(−q / (2σ²)); σ from an obstacle radius r and the value ε
  wanted at r: σ = sqrt(−r² / (2 ln ε)) (:func:`sigma_from_radius`), so h(r²) = ε.
* :class:`BumpProfile`      h = exp(1 − 1 / (1 − q/R²)) for q < R², 0 beyond: a C^∞ bump with
  compact support of radius R and h(0) = 1. This is the "barrier-type" kernel: unlike the
  Gaussian it is *exactly* zero beyond R, so an obstacle leaves the rest of the learned manifold
  untouched. (The paper's printed barrier exp(a / (b(ρ − r)^b)) does not decay away from the
  obstacle and is undefined inside it; it is not implemented.) The same profile, with R = r and
  q the mean squared distance to the k nearest training points, is the normalised bump α of
  :class:`BumpedEmbedding` (the paper's α carries a factor 1/e, which would make α(data) = 1/e).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import torch
from torch import Tensor, nn

from geods_cli.geometry.embedding import Embedding, Jet

__all__ = [
    "AmbientKernels",
    "BumpProfile",
    "BumpedEmbedding",
    "ChartKernels",
    "GaussianProfile",
    "Profile",
    "RadialKernels",
    "VelocityGatedKernels",
    "sigma_from_radius",
    "velocity_gate",
]


def sigma_from_radius(radius: float | Tensor, epsilon: float = 0.5) -> float | Tensor:
    """Gaussian width σ = sqrt(−r² / (2 ln ε)) such that exp(−r²/(2σ²)) = ε.

    Parameters
    ----------
    radius : float or Tensor
        Obstacle radius r > 0 (any shape).
    epsilon : float
        Kernel value wanted at distance r, 0 < ε < 1 (authors: 0.5; the paper's text: ≤ 1e-3).
    """
    if not 0.0 < epsilon < 1.0:
        raise ValueError(f"kernel value at the radius must lie in (0, 1), got epsilon={epsilon}")
    if isinstance(radius, Tensor):
        if (radius <= 0).any():
            raise ValueError("obstacle radii must be positive")
        return radius * math.sqrt(-1.0 / (2.0 * math.log(epsilon)))
    if radius <= 0:
        raise ValueError(f"obstacle radius must be positive, got {radius}")
    return float(radius) * math.sqrt(-1.0 / (2.0 * math.log(epsilon)))


def _float(t: Tensor | float, exact: bool = False) -> Tensor:
    """A floating tensor. Python numbers and integers become the default dtype, or float64 when
    ``exact`` (parameters, cast later to the dtype of the centres without a float32 round trip)."""
    if not isinstance(t, Tensor):
        t = torch.as_tensor(t, dtype=torch.float64 if exact else None)
    return t if t.is_floating_point() else t.to(torch.float64 if exact else torch.get_default_dtype())


# --------------------------------------------------------------------------------------------
# Profiles h(q) of the squared distance q, one parameter per kernel (shape (N,))
# --------------------------------------------------------------------------------------------


class Profile(nn.Module, ABC):
    """A radial profile h_i(q) of the squared distance, with its first two q-derivatives."""

    @abstractmethod
    def value(self, q: Tensor) -> Tensor:
        """h(q), q of shape (B, N) → (B, N); autograd-differentiable (used by the oracle)."""

    @abstractmethod
    def derivatives(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(h, h', h'') at q, each (B, N), derivatives with respect to q."""


class GaussianProfile(Profile):
    """h(q) = exp(−q / (2σ²)); h' = −h / (2σ²); h'' = h / (4σ⁴).

    Parameters
    ----------
    sigma : Tensor, shape (N,) or float
        Kernel widths σ_i > 0.
    """

    def __init__(self, sigma: Tensor | float):
        super().__init__()
        s = _float(sigma, exact=True).reshape(-1)
        if (s <= 0).any():
            raise ValueError("Gaussian kernel widths must be positive")
        self.register_buffer("sigma", s.clone())

    def value(self, q: Tensor) -> Tensor:
        return torch.exp(-q / (2.0 * self.sigma**2))

    def derivatives(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        s2 = self.sigma**2
        h = torch.exp(-q / (2.0 * s2))
        return h, -h / (2.0 * s2), h / (4.0 * s2 * s2)


class BumpProfile(Profile):
    """h(q) = exp(1 − 1/u), u = 1 − q/R² for q < R², else 0 (C^∞, h(0) = 1, support radius R).

    With c = 1/R²:  h' = −c h / u²,  h'' = c² h (1 − 2u) / u⁴  (all zero outside the support).

    Parameters
    ----------
    support : Tensor, shape (N,) or float
        Support radii R_i > 0.
    """

    def __init__(self, support: Tensor | float):
        super().__init__()
        r = _float(support, exact=True).reshape(-1)
        if (r <= 0).any():
            raise ValueError("bump support radii must be positive")
        self.register_buffer("support", r.clone())

    def _u(self, q: Tensor) -> tuple[Tensor, Tensor]:
        u = 1.0 - q / self.support**2
        inside = u > 1e-12
        # a safe u outside the support keeps autograd free of NaN from the unused branch
        return torch.where(inside, u, torch.ones_like(u)), inside

    def value(self, q: Tensor) -> Tensor:
        u, inside = self._u(q)
        return torch.where(inside, torch.exp(1.0 - 1.0 / u), torch.zeros_like(u))

    def derivatives(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        u, inside = self._u(q)
        c = 1.0 / self.support**2
        h = torch.where(inside, torch.exp(1.0 - 1.0 / u), torch.zeros_like(u))
        return h, -c * h / u**2, c * c * h * (1.0 - 2.0 * u) / u**4


def _as_weights(weights: Tensor | float, count: int, n_out: int | None) -> Tensor:
    w = _float(weights, exact=True)
    if w.ndim == 0:
        w = w.expand(count)
    if w.ndim == 1:
        w = w.reshape(count, 1)
        if n_out is not None and n_out != 1:
            w = w.expand(count, n_out)
    if w.shape[0] != count:
        raise ValueError(f"got {w.shape[0]} kernel weights for {count} centres")
    return w.clone()


# --------------------------------------------------------------------------------------------
# Radial kernel sums
# --------------------------------------------------------------------------------------------


class RadialKernels(Embedding):
    """f(x) = Σ_i η_i h_i(q_i(x)) with the jet of q_i supplied by a subclass.

    The per-kernel weights can be overridden per batch point (``weighted_jet``): that is how
    :class:`VelocityGatedKernels` applies a velocity-dependent η_i(x, ẋ) that the derivatives
    treat as a constant.

    Parameters
    ----------
    centres : Tensor, shape (N, d)
        Kernel centres x̄_i in the chart.
    profile : Profile
        Radial profile (one parameter per centre).
    weights : Tensor, shape (N,) or (N, n), or float
        Deformation weights η_i (the height of each kernel on the graph component it adds to).
    n_out : int, optional
        Number of graph components; a scalar or vector weight is broadcast to all n columns.
    """

    def __init__(self, centres: Tensor, profile: Profile, weights: Tensor | float = 1.0, n_out: int | None = None):
        super().__init__()
        c = _float(centres)
        if c.ndim != 2:
            raise ValueError(f"kernel centres must have shape (N, d), got {tuple(c.shape)}")
        self.register_buffer("centres", c.clone())
        self.profile = profile.to(c.dtype)
        self.register_buffer("weights", _as_weights(weights, c.shape[0], n_out).to(c.dtype))
        self.dim, self.n_out = c.shape[1], self.weights.shape[1]

    @property
    def count(self) -> int:
        """Number of kernels N."""
        return self.centres.shape[0]

    # hooks ------------------------------------------------------------------------------
    @abstractmethod
    def squared_distance(self, x: Tensor) -> Tensor:
        """q_i(x), shape (B, N); autograd-differentiable."""

    @abstractmethod
    def squared_distance_jet(self, x: Tensor, v: Tensor | None) -> tuple[Tensor, Tensor, Tensor | None]:
        """(q (B, N), ∇q (B, N, d), vᵀ∇²q v (B, N) or None)."""

    # embedding --------------------------------------------------------------------------
    def kernel_values(self, x: Tensor) -> Tensor:
        """k_i(x) = h_i(q_i(x)), shape (B, N)."""
        return self.profile.value(self.squared_distance(x))

    def forward(self, x: Tensor) -> Tensor:
        return self.kernel_values(x) @ self.weights

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        return self.weighted_jet(x, v, None)

    def weighted_jet(self, x: Tensor, v: Tensor | None, scale: Tensor | None) -> Jet:
        """Jet of Σ_i s_{b,i} η_i k_i with per-point factors s (B, N) held constant (None: s = 1).

        Returns
        -------
        Jet
            value (B, n) = Σ_i s_i η_i h_i;  grad (B, n, d) = Σ_i s_i η_i h_i' ∇q_i;
            hvv (B, n) = Σ_i s_i η_i (h_i'' (∇q_i·v)² + h_i' vᵀ∇²q_i v).
        """
        q, dq, qvv = self.squared_distance_jet(x, v)
        h, h1, h2 = self.profile.derivatives(q)
        w = self.weights
        if scale is not None:
            h, h1, h2 = h * scale, h1 * scale, h2 * scale
        value = h @ w
        grad = torch.einsum("bi,bid,ia->bad", h1, dq, w)
        hvv = None
        if v is not None:
            dqv = (dq * v.unsqueeze(1)).sum(-1)  # (B, N)
            hvv = (h2 * dqv * dqv + h1 * qvv) @ w
        return Jet(value, grad, hvv)

    def extra_repr(self) -> str:
        return f"N={self.count}, dim={self.dim}, n_out={self.n_out}"


class ChartKernels(RadialKernels):
    """Kernels in the chart: q_i = |x − x̄_i|², ∇q_i = 2(x − x̄_i), vᵀ∇²q_i v = 2|v|².

    ``SumEmbedding(psi, ChartKernels(...))`` is the paper's direct deformation ψ̂ = ψ + Σ η_i k;
    on a flat base (ψ ≡ 0) it is also the classical method.
    """

    def squared_distance(self, x: Tensor) -> Tensor:
        e = x.unsqueeze(1) - self.centres  # (B, N, d)
        return (e * e).sum(-1)

    def squared_distance_jet(self, x, v):
        e = x.unsqueeze(1) - self.centres
        q = (e * e).sum(-1)
        qvv = None if v is None else 2.0 * (v * v).sum(-1, keepdim=True).expand_as(q)
        return q, 2.0 * e, qvv


class AmbientKernels(RadialKernels):
    """Kernels in the ambient space of Ψ(x) = [x, ψ(x)]: the classical obstacle metric.

    q_i(x) = |Ψ(x) − ȳ_i|² = |x − x̄_i|² + |ψ(x) − ψ(x̄_i)|², ȳ_i = Ψ(x̄_i). With e = x − x̄_i,
    e_ψ = ψ(x) − ψ(x̄_i) (n-vector), J = ∇ψ (n × d) and vᵀH_ψ v (n-vector) from ψ's jet:

        ∇q_i = 2 (e + Jᵀ e_ψ),   vᵀ∇²q_i v = 2 (|v|² + |J v|² + e_ψ · vᵀH_ψ v).

    The graph component f(x) = Σ_i η_i k(Ψ(x), ȳ_i) pulls back H = I + ∇k∇kᵀ (the ambient
    metric of the paper's eq. for the classical method): G = I + ∇ψ∇ψᵀ + ∇f∇fᵀ.

    Parameters
    ----------
    base : Embedding
        The learned ψ whose graph the obstacle lives on (not a trainable part of this module's
        output: ψ's parameters are shared, not copied).
    centres, profile, weights
        As :class:`RadialKernels`; ``weights`` default to one component (n = 1).
    """

    def __init__(self, base: Embedding, centres: Tensor, profile: Profile, weights: Tensor | float = 1.0):
        super().__init__(centres, profile, weights, n_out=None)
        if base.dim != self.dim:
            raise ValueError(f"obstacle centres are {self.dim}-D but the embedding is {base.dim}-D")
        self.base = base

    def obstacle_heights(self) -> Tensor:
        """ψ(x̄_i), shape (N, n_ψ): the ambient obstacle positions are ȳ_i = [x̄_i, ψ(x̄_i)]."""
        return self.base(self.centres)

    def squared_distance(self, x: Tensor) -> Tensor:
        e = x.unsqueeze(1) - self.centres
        ef = self.base(x).unsqueeze(1) - self.obstacle_heights()  # (B, N, n_ψ)
        return (e * e).sum(-1) + (ef * ef).sum(-1)

    def squared_distance_jet(self, x, v):
        bj = self.base.jet(x, v)
        e = x.unsqueeze(1) - self.centres  # (B, N, d)
        ef = bj.value.unsqueeze(1) - self.obstacle_heights()  # (B, N, n)
        q = (e * e).sum(-1) + (ef * ef).sum(-1)
        dq = 2.0 * (e + torch.einsum("bia,bad->bid", ef, bj.grad))
        qvv = None
        if v is not None:
            jv = (bj.grad @ v.unsqueeze(-1)).squeeze(-1)  # (B, n)
            s = (v * v).sum(-1) + (jv * jv).sum(-1)  # (B,)
            qvv = 2.0 * (s.unsqueeze(1) + (ef * bj.hvv.unsqueeze(1)).sum(-1))
        return q, dq, qvv


# --------------------------------------------------------------------------------------------
# Velocity-dependent deformation
# --------------------------------------------------------------------------------------------


def velocity_gate(x: Tensor, v: Tensor, centres: Tensor, tau: float, cos_ref: float = 0.0, eps: float = 1e-12) -> Tensor:
    """Gate s_i(x, ẋ) = 1 / (1 + exp(−τ (cos∠(ẋ, x̄_i − x) − cos θ_ref))), shape (B, N).

    ≈ 1 while the motion approaches x̄_i (ẋ points toward the centre), ≈ 0 once it moves away.
    The paper's eq. (7) prints the cosine of (x − x̄_i, ẋ), which would switch the deformation on
    when *leaving* the obstacle; its text (and docs/design.md §2) describe the behaviour implemented
    here. At rest (ẋ = 0, or x on a centre) the cosine is taken as −1: a motion that does not
    approach the obstacle does not deform the space (so the hybrid field of
    :class:`~geods_cli.dynamics.modifiers.HybridDS` is harmonic at rest and cannot stall there).

    Parameters
    ----------
    x, v : Tensor, shape (B, d)
    centres : Tensor, shape (N, d)
    tau : float
        Steepness τ of the sigmoid.
    cos_ref : float
        cos θ_ref, the cosine at which the gate is ½ (θ_ref = π/2: cos_ref = 0).
    """
    toward = centres.unsqueeze(0) - x.unsqueeze(1)  # (B, N, d)
    num = (toward * v.unsqueeze(1)).sum(-1)
    den = toward.norm(dim=-1) * v.norm(dim=-1, keepdim=True)
    cos = torch.where(den > eps, num / den.clamp_min(eps), torch.full_like(num, -1.0))
    return torch.sigmoid(tau * (cos - cos_ref))


class VelocityGatedKernels(Embedding):
    """Velocity-dependent deformation Σ_i η_i s_i(x, ẋ) k_i(x), the gate s_i held constant.

    ``jet(x, v)`` multiplies each kernel by :func:`velocity_gate` evaluated at (x, v) and
    differentiates the kernels only (the paper's footnote: η_i "must be treated as constant in
    the derivation of the geometrical terms"). Without a velocity (``jet(x)``, ``forward(x)``:
    metric plots, the Lyapunov function, first-order systems) every gate is open, i.e. the
    static deformation is returned.

    Parameters
    ----------
    kernels : RadialKernels
        The static deformation (chart or ambient kernels).
    tau : float
        Sigmoid steepness τ (default 10).
    cos_ref : float
        cos θ_ref (default 0: θ_ref = π/2, the paper's "safe option").
    """

    def __init__(self, kernels: RadialKernels, tau: float = 10.0, cos_ref: float = 0.0):
        super().__init__()
        self.kernels = kernels
        self.tau, self.cos_ref = float(tau), float(cos_ref)
        self.dim, self.n_out = kernels.dim, kernels.n_out

    def gate(self, x: Tensor, v: Tensor) -> Tensor:
        """s_i(x, ẋ), shape (B, N)."""
        return velocity_gate(x, v, self.kernels.centres, self.tau, self.cos_ref)

    def forward(self, x: Tensor) -> Tensor:
        return self.kernels(x)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        if v is None:
            return self.kernels.jet(x)
        return self.kernels.weighted_jet(x, v, self.gate(x, v))

    def extra_repr(self) -> str:
        return f"tau={self.tau}, cos_ref={self.cos_ref}"


# --------------------------------------------------------------------------------------------
# Bump: flatten the space away from the demonstrations
# --------------------------------------------------------------------------------------------


class BumpedEmbedding(Embedding):
    """ψ_b(x) = α(x) ψ(x), α = 1 on the data and 0 beyond a radius r (paper, "Locally Active
    Space Deformation").

    α(x) = h(m(x)) with h the :class:`BumpProfile` of support r and m(x) = (1/k) Σ_{j ∈ N_k(x)}
    |x − p_j|², the mean squared distance to the k nearest training points p_j (k = 1: the
    squared distance to the nearest one, the paper's choice, and α = 1 exactly on the data; k > 1
    smooths α, whose value on the data is then exp(1 − 1/(1 − m/r²)) < 1 for the small m between
    neighbours). For a fixed neighbour set

        ∇m = (2/k) Σ_j (x − p_j),   vᵀ∇²m v = 2|v|²,
        ∇α = h'(m) ∇m,              vᵀ∇²α v = h''(m)(∇m·v)² + 2 h'(m)|v|²,
        ∇ψ_b = α ∇ψ + ψ ∇α,         vᵀH_b v = α vᵀH_ψ v + 2 (∇α·v)(∇ψ·v) + ψ vᵀ∇²α v.

    m is continuous everywhere; its derivative jumps where the neighbour set changes (k ≥ 2) —
    the same regularity as the paper's k-nearest-neighbour distance.

    Parameters
    ----------
    base : Embedding
        ψ.
    data : Tensor, shape (M, d)
        Training positions.
    radius : float
        r: ψ is switched off beyond this distance from the data.
    neighbours : int
        k (default 1).
    """

    def __init__(self, base: Embedding, data: Tensor, radius: float, neighbours: int = 1):
        super().__init__()
        p = _float(data)
        if p.ndim != 2 or p.shape[1] != base.dim:
            raise ValueError(f"bump data must have shape (M, {base.dim}), got {tuple(p.shape)}")
        if neighbours < 1 or neighbours > p.shape[0]:
            raise ValueError(f"bump needs 1 ≤ k ≤ {p.shape[0]} neighbours, got {neighbours}")
        if radius <= 0:
            raise ValueError(f"bump radius must be positive, got {radius}")
        self.base = base
        self.register_buffer("data", p.clone())
        self.neighbours, self.radius = int(neighbours), float(radius)
        self.profile = BumpProfile(torch.tensor([self.radius], dtype=p.dtype))
        self.dim, self.n_out = base.dim, base.n_out

    def _nearest(self, x: Tensor) -> Tensor:
        """Differences x − p_j to the k nearest data points, shape (B, k, d)."""
        data = self.data.to(x.dtype)
        with torch.no_grad():
            xd = x.detach()
            d2 = (xd * xd).sum(-1, keepdim=True) - 2.0 * xd @ data.t() + (data * data).sum(-1)
            idx = d2.topk(self.neighbours, dim=-1, largest=False).indices  # (B, k)
        return x.unsqueeze(1) - data[idx]

    def alpha(self, x: Tensor) -> Tensor:
        """α(x), shape (B,)."""
        e = self._nearest(x)
        m = (e * e).sum(-1).mean(-1, keepdim=True)
        return self.profile.value(m)[:, 0]

    def forward(self, x: Tensor) -> Tensor:
        return self.alpha(x).unsqueeze(-1) * self.base(x)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        e = self._nearest(x)  # (B, k, d)
        m = (e * e).sum(-1).mean(-1, keepdim=True)  # (B, 1)
        h, h1, h2 = self.profile.derivatives(m)
        dm = 2.0 * e.mean(1)  # (B, d)
        a = h  # (B, 1)
        da = h1 * dm  # (B, d)
        bj = self.base.jet(x, v)
        value = a * bj.value
        grad = a.unsqueeze(-1) * bj.grad + bj.value.unsqueeze(-1) * da.unsqueeze(1)
        hvv = None
        if v is not None:
            dmv = (dm * v).sum(-1, keepdim=True)
            avv = h2 * dmv * dmv + 2.0 * h1 * (v * v).sum(-1, keepdim=True)  # (B, 1)
            dav = (da * v).sum(-1, keepdim=True)  # (B, 1)
            dpv = (bj.grad @ v.unsqueeze(-1)).squeeze(-1)  # (B, n)
            hvv = a * bj.hvv + 2.0 * dav * dpv + bj.value * avv
        return Jet(value, grad, hvv)

    def extra_repr(self) -> str:
        return f"M={self.data.shape[0]}, radius={self.radius}, neighbours={self.neighbours}"
