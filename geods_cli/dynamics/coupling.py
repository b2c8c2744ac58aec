r"""The affine coupling layers of a learned diffeomorphism: random-Fourier-feature networks,
the coupling layer with its closed-form Jacobian, inverse and inverse-Jacobian action, the masks
of a chain, and the data box's normalisation. :mod:`geods_cli.dynamics.flows` (Euclideanizing
Flows) builds its Φ from them; its module docstring gives the maths and the index conventions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

__all__ = ["AffineCoupling", "CouplingState", "RandomFourierFeatures", "alternating_masks", "box_normalisation",
           "check_points"]


def check_points(x: Tensor, dim: int, name: str = "x") -> None:
    if x.ndim != 2 or x.shape[1] != dim:
        raise ValueError(f"{name} must have shape (B, {dim}), got {tuple(x.shape)}")


# --------------------------------------------------------------------------------------------
# Random Fourier features
# --------------------------------------------------------------------------------------------


class RandomFourierFeatures(nn.Module):
    r"""Random-Fourier-feature network :math:`r(x) = L\,\sqrt{2/F}\cos(W x + \beta) + c`.

    The frequencies :math:`W \sim \mathcal N(0, I/\ell^2)` (shape ``(F, in_dim)``) and phases
    :math:`\beta \sim \mathcal U(0, 2\pi)` (shape ``(F,)``) are fixed buffers; the features
    approximate a squared-exponential kernel of lengthscale :math:`\ell`. The linear output
    layer ``output`` (weight :math:`L`, ``(out_dim, F)``, bias :math:`c`) is the only trainable
    part and starts at zero, so :math:`r \equiv 0` at initialisation.

    Parameters
    ----------
    in_dim, n_features, out_dim : int
        Input dimension, number of features ``F``, output dimension.
    lengthscale : float
        Kernel lengthscale :math:`\ell > 0`.
    seed : int
        Seed of the ``torch.Generator`` used when ``generator`` is not given.
    generator : torch.Generator, optional
        Draw ``W`` and ``β`` from this generator instead (the flow passes one generator through
        all its layers so one seed fixes the whole model).
    """

    def __init__(
        self,
        in_dim: int,
        n_features: int,
        lengthscale: float,
        out_dim: int,
        *,
        seed: int = 0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        if in_dim < 1 or n_features < 1 or out_dim < 1:
            raise ValueError(
                "in_dim, n_features, out_dim must be positive, "
                f"got {in_dim}, {n_features}, {out_dim}"
            )
        if not lengthscale > 0:
            raise ValueError(f"lengthscale must be positive, got {lengthscale}")
        gen = generator if generator is not None else torch.Generator().manual_seed(seed)
        dtype = torch.get_default_dtype()
        w = torch.randn(n_features, in_dim, generator=gen, dtype=torch.float64) / lengthscale
        b = torch.rand(n_features, generator=gen, dtype=torch.float64) * (2.0 * math.pi)
        self.register_buffer("weight", w.to(dtype))  # W, (F, in_dim)
        self.register_buffer("phase", b.to(dtype))  # β, (F,)
        self.in_dim, self.n_features, self.out_dim = in_dim, n_features, out_dim
        self.lengthscale = float(lengthscale)
        self.amplitude = math.sqrt(2.0 / n_features)
        self.output = nn.Linear(n_features, out_dim)
        nn.init.zeros_(self.output.weight)
        nn.init.zeros_(self.output.bias)

    def preactivation(self, x: Tensor) -> Tensor:
        r""":math:`z = W x + \beta`. ``x``: ``(B, in_dim)`` → ``(B, F)``."""
        return torch.addmm(self.phase, x, self.weight.T)

    def forward(self, x: Tensor) -> Tensor:
        r""":math:`r(x)`. ``x``: ``(B, in_dim)`` → ``(B, out_dim)``."""
        return self.features_to_output(torch.cos(self.preactivation(x)))

    def features_to_output(self, cos_z: Tensor) -> Tensor:
        r""":math:`L \sqrt{2/F} \cos z + c` from ``cos_z`` ``(B, F)``; the amplitude is folded
        into the ``(out_dim, F)`` weight rather than the ``(B, F)`` features."""
        weight = self.output.weight * self.amplitude
        return torch.nn.functional.linear(cos_z, weight, self.output.bias)

    def value_and_jacobian(self, x: Tensor) -> tuple[Tensor, Tensor]:
        r""":math:`r(x)` ``(B, out_dim)`` and :math:`\partial r/\partial x
        = -L \operatorname{diag}(\sqrt{2/F}\sin z) W` ``(B, out_dim, in_dim)``.

        :math:`\cos z` and :math:`\sin z` come from one autograd node (:class:`_CosSin`) whose
        backward reuses them, and the Jacobian is one skinny product :math:`\sin z\, K^\top`
        with :math:`K_{(o,i),f} = -\sqrt{2/F} L_{of} W_{fi}` (``(out_dim·in_dim, F)``), so no
        ``(B, F)`` outer product is ever formed.
        """
        cos_z, sin_z = _CosSin.apply(self.preactivation(x))
        k = (-self.amplitude) * self.output.weight.unsqueeze(1) * self.weight.T.unsqueeze(0)
        jac = (sin_z @ k.reshape(-1, self.n_features).T).view(x.shape[0], self.out_dim, self.in_dim)
        return self.features_to_output(cos_z), jac

    def jacobian(self, x: Tensor) -> Tensor:
        r""":math:`\partial r/\partial x`. ``x``: ``(B, in_dim)`` → ``(B, out_dim, in_dim)``."""
        return self.value_and_jacobian(x)[1]


class _CosSin(torch.autograd.Function):
    r"""``(cos z, sin z)`` with backward :math:`\bar z = -\bar c \sin z + \bar s \cos z` from
    the saved outputs (autograd of separate ``cos``/``sin`` would evaluate both again).

    The backward is written in differentiable torch ops, so double backward works, and
    ``generate_vmap_rule`` makes it usable under ``torch.func`` (jacrev, vmap).
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(z: Tensor) -> tuple[Tensor, Tensor]:
        return torch.cos(z), torch.sin(z)

    @staticmethod
    def setup_context(ctx: Any, inputs: tuple[Tensor], output: tuple[Tensor, Tensor]) -> None:
        ctx.save_for_backward(*output)

    @staticmethod
    def backward(ctx: Any, grad_cos: Tensor | None, grad_sin: Tensor | None) -> Tensor:
        cos_z, sin_z = ctx.saved_tensors
        if grad_sin is None:
            return -grad_cos * sin_z
        if grad_cos is None:
            return grad_sin * cos_z
        return torch.addcmul(grad_sin * cos_z, grad_cos, sin_z, value=-1.0)


# --------------------------------------------------------------------------------------------
# Affine coupling layer
# --------------------------------------------------------------------------------------------


class CouplingState(NamedTuple):
    r"""What one coupling layer's forward pass keeps for its Jacobian actions.

    ``coupling`` is the lower-left block :math:`C = \operatorname{diag}(x_b \odot e^{s})\,
    \partial s/\partial x_a + \partial t/\partial x_a`, ``(B, n_b, n_a)``; ``exp_s`` is
    :math:`e^{s(x_a)}`, ``(B, n_b)``.
    """

    coupling: Tensor
    exp_s: Tensor


def alternating_masks(dim: int, n_layers: int) -> list[list[bool]]:
    r"""Conditioning masks of a coupling chain (``True`` = conditioning block :math:`a`).

    Layer ``k`` uses the split :math:`A = \{0..\lfloor d/2\rfloor - 1\}`,
    :math:`B = \{\lfloor d/2\rfloor..d-1\}` with the roles of :math:`A, B` swapped on odd layers,
    so consecutive layers transform complementary blocks. For :math:`d = 2` this is exactly
    "0 conditions 1, then 1 conditions 0". For :math:`d \ge 3` the coordinates are also rotated
    by :math:`\lfloor k/2 \rfloor` so every pair of coordinates eventually conditions the other
    (with a fixed split, coordinates inside one block would never condition each other).

    Returns
    -------
    list of ``n_layers`` lists of ``dim`` booleans.
    """
    if dim < 2:
        raise ValueError(f"coupling layers need dim >= 2, got {dim}")
    n_a = dim // 2
    masks = []
    for k in range(n_layers):
        shift = (k // 2) % dim if dim >= 3 else 0
        first = [(i - shift) % dim < n_a for i in range(dim)]
        masks.append(first if k % 2 == 0 else [not m for m in first])
    return masks


class AffineCoupling(nn.Module):
    r"""Affine coupling layer :math:`y_a = x_a,\; y_b = x_b \odot e^{s(x_a)} + t(x_a)`.

    :math:`[s_{raw}, t] = r(x_a)` from one :class:`RandomFourierFeatures` network with
    ``2 n_b`` outputs (``s`` and ``t`` share the features), and
    :math:`s = s_{max}\tanh(s_{raw}/s_{max})`.

    Parameters
    ----------
    dim : int
        State dimension ``d >= 2``.
    mask : sequence of bool, length ``d``
        ``True`` marks the conditioning coordinates :math:`a` (both blocks non-empty).
    n_features : int
        Number of Fourier features ``F``.
    lengthscale : float
        RFF lengthscale.
    s_max : float
        Bound on :math:`|s|` (see module docstring).
    seed, generator
        Randomness of the RFF buffers, as in :class:`RandomFourierFeatures`.
    """

    def __init__(
        self,
        dim: int,
        mask: Sequence[bool],
        n_features: int,
        lengthscale: float,
        *,
        s_max: float = 3.0,
        seed: int = 0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        mask = [bool(m) for m in mask]
        if len(mask) != dim:
            raise ValueError(f"mask must have {dim} entries, got {len(mask)}")
        if all(mask) or not any(mask):
            raise ValueError(
                f"mask must have both conditioning and transformed entries, got {mask}"
            )
        if not s_max > 0:
            raise ValueError(f"s_max must be positive, got {s_max}")
        self.dim = dim
        self.mask = tuple(mask)
        self.s_max = float(s_max)
        a_idx = [i for i, m in enumerate(mask) if m]
        b_idx = [i for i, m in enumerate(mask) if not m]
        self.register_buffer("a_idx", torch.tensor(a_idx, dtype=torch.long), persistent=False)
        self.register_buffer("b_idx", torch.tensor(b_idx, dtype=torch.long), persistent=False)
        self.n_b = len(b_idx)
        self.net = RandomFourierFeatures(
            len(a_idx), n_features, lengthscale, 2 * self.n_b, seed=seed, generator=generator
        )

    def _scale_shift(self, out: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(s, t, ds/ds_raw)`` from the RFF output ``out = [s_raw, t]``, ``(B, 2 n_b)``."""
        s_raw, t = out[:, : self.n_b], out[:, self.n_b :]
        th = torch.tanh(s_raw / self.s_max)
        return self.s_max * th, t, 1.0 - th * th

    def forward_with_state(self, x: Tensor) -> tuple[Tensor, CouplingState]:
        r""":math:`y = \phi_k(x)` and the :class:`CouplingState` for the Jacobian actions.

        ``x``: ``(B, d)`` → ``y``: ``(B, d)``.
        """
        x_a, x_b = x.index_select(1, self.a_idx), x.index_select(1, self.b_idx)
        out, dr = self.net.value_and_jacobian(x_a)  # (B, 2 n_b), (B, 2 n_b, n_a)
        s, t, dsq = self._scale_shift(out)
        exp_s = torch.exp(s)
        xb_exp_s = x_b * exp_s
        coupling = (xb_exp_s * dsq).unsqueeze(-1) * dr[:, : self.n_b] + dr[:, self.n_b :]
        return x.index_copy(1, self.b_idx, xb_exp_s + t), CouplingState(coupling, exp_s)

    def forward(self, x: Tensor) -> Tensor:
        r""":math:`y = \phi_k(x)`, ``(B, d)`` → ``(B, d)``."""
        x_a, x_b = x.index_select(1, self.a_idx), x.index_select(1, self.b_idx)
        s, t, _ = self._scale_shift(self.net(x_a))
        return x.index_copy(1, self.b_idx, x_b * torch.exp(s) + t)

    def inverse(self, y: Tensor) -> Tensor:
        r"""Exact inverse :math:`x_a = y_a,\; x_b = (y_b - t(y_a)) \odot e^{-s(y_a)}`."""
        y_a, y_b = y.index_select(1, self.a_idx), y.index_select(1, self.b_idx)
        s, t, _ = self._scale_shift(self.net(y_a))
        return y.index_copy(1, self.b_idx, (y_b - t) * torch.exp(-s))

    def solve_jacobian(self, state: CouplingState, v: Tensor) -> Tensor:
        r""":math:`u = J_k(x)^{-1} v`: :math:`u_a = v_a`, :math:`u_b = e^{-s} \odot (v_b - C v_a)`.

        Parameters
        ----------
        state : CouplingState
            From :meth:`forward_with_state` at the layer input ``x``.
        v : Tensor, (B, d)

        Returns
        -------
        Tensor, (B, d)
        """
        v_a, v_b = v.index_select(1, self.a_idx), v.index_select(1, self.b_idx)
        c_va = (state.coupling @ v_a.unsqueeze(-1)).squeeze(-1)
        return v.index_copy(1, self.b_idx, (v_b - c_va) / state.exp_s)

    def jacobian_vector(self, state: CouplingState, v: Tensor) -> Tensor:
        r""":math:`J_k(x) v`: :math:`(J v)_a = v_a`, :math:`(J v)_b = e^{s} \odot v_b + C v_a`.

        ``v``: ``(B, d)`` → ``(B, d)``.
        """
        v_a, v_b = v.index_select(1, self.a_idx), v.index_select(1, self.b_idx)
        c_va = (state.coupling @ v_a.unsqueeze(-1)).squeeze(-1)
        return v.index_copy(1, self.b_idx, state.exp_s * v_b + c_va)

    def jacobian(self, x: Tensor) -> Tensor:
        r"""Dense layer Jacobian at ``x``: ``(B, d)`` → ``(B, d, d)`` (:meth:`dense_jacobian`)."""
        return self.dense_jacobian(self.forward_with_state(x)[1])

    def dense_jacobian(self, state: CouplingState) -> Tensor:
        r"""Dense layer Jacobian ``(B, d, d)``: identity on :math:`a`, :math:`C` in the
        :math:`(b, a)` block, :math:`\operatorname{diag}(e^{s})` in the :math:`(b, b)` block."""
        e = state.exp_s
        jac = torch.eye(self.dim, dtype=e.dtype, device=e.device).repeat(e.shape[0], 1, 1)
        bi, ai = self.b_idx, self.a_idx
        jac[:, bi.unsqueeze(1), ai.unsqueeze(0)] = state.coupling
        jac[:, bi, bi] = state.exp_s
        return jac


# --------------------------------------------------------------------------------------------
# The flow and its dynamical system
# --------------------------------------------------------------------------------------------


def box_normalisation(
    x: Tensor, half_width: float = 0.5, isotropic: bool = True
) -> tuple[Tensor, Tensor]:
    r"""``(offset, scale)`` that map the bounding box of ``x`` into :math:`[-h, h]^d`.

    :math:`x_n = (x - \text{offset}) \cdot \text{scale}` with offset the box centre and scale
    :math:`2h / \text{extent}` (one common factor, the largest extent, when ``isotropic``, so
    angles and the shape of the motion are preserved). ``x``: ``(N, d)`` → two ``(d,)`` tensors.
    """
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (N, d) with N > 0, got {tuple(x.shape)}")
    lo, hi = x.min(0).values, x.max(0).values
    extent = hi - lo
    if isotropic:
        extent = extent.max().expand_as(lo)
    extent = torch.where(extent > 0, extent, torch.ones_like(extent))
    return (lo + hi) / 2, (2.0 * half_width) / extent
