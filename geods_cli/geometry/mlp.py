"""ψ as a multilayer perceptron with an analytic forward-mode jet.

The jet propagates, layer by layer, the value h, the Jacobian ∂h/∂x (d columns) and the second
directional derivative s = d²h/dt² along a velocity v. For z = W h + b and h' = σ(z):

    ∂z = W ∂h,   t = ∂z v,   s_z = W s_h,   ∂h' = σ'(z) ∂z,   s_h' = σ'(z) s_z + σ''(z) t²

Each slot (z, the d Jacobian columns, t and s) is its own contiguous (B, w) block with its own
matrix product: a jet costs about d + 2 forward passes, and stays differentiable by autograd for
training (no double backward, no Hessian). Separate products beat one product of the stacked
slots on CPU: no concatenation copy, and operands that stay in cache.

Without a velocity (the first-order field, the metric) and with one graph component, the gradient
comes instead from one reverse sweep, u_L = w_out, u_l = (u_{l+1} W_{l+1}) ⊙ σ'(z_l), ∇ψ = u_1 W_1,
as the autograd function :class:`_ReverseGradient`, whose backward is the sweep's vector–Jacobian
product written out (docs/design.md §1): two matrix products per hidden layer forward instead of
d + 1, and no slot copies. ``tests/geometry/test_closed_form.py`` checks both paths against
autograd, the backward by ``gradcheck``.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor, nn

from geods_cli.geometry.embedding import Embedding, Jet

# name → (σ, (y, z) ↦ (σ'(z), σ''(z))) ; y = σ(z) is passed to reuse it.
_Deriv = Callable[[Tensor, Tensor], tuple[Tensor, Tensor]]


def _tanh(z: Tensor) -> Tensor:
    """tanh z computed as 2σ(2z) − 1: the same function (within float32 rounding), and on CPU
    several times faster than ``torch.tanh`` (``make bench``)."""
    return torch.sigmoid(2.0 * z) * 2.0 - 1.0


def _tanh_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    d1 = 1.0 - y * y
    return d1, -2.0 * y * d1


def _softplus_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    s = torch.sigmoid(z)
    return s, s * (1.0 - s)


def _sigmoid_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    d1 = y * (1.0 - y)
    return d1, d1 * (1.0 - 2.0 * y)


def _sin_d(y: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
    return torch.cos(z), -y


ACTIVATIONS: dict[str, tuple[Callable[[Tensor], Tensor], _Deriv]] = {
    "tanh": (_tanh, _tanh_d),
    "softplus": (nn.functional.softplus, _softplus_d),
    "sigmoid": (torch.sigmoid, _sigmoid_d),
    "sin": (torch.sin, _sin_d),
}


def _reverse_sweep(x: Tensor, sigma, deriv, params) -> tuple[Tensor, Tensor, list[Tensor]]:
    """ψ(x) (B, 1), ∇ψ(x) (B, d) of a one-output MLP with weights ``params`` = (W_1, b_1, …, W_L, b_L)
    by the reverse sweep of :class:`_ReverseGradient`, and what its backward needs (y, d, σ'', u, p
    of the hidden layers). Plain tensor code: also the inference path (no graph, traceable)."""
    W, b = params[0::2], params[1::2]
    n_hidden = len(W) - 1
    z = torch.nn.functional.linear(x, W[0], b[0])
    ys, d1s, d2s = [], [], []
    for l in range(1, n_hidden + 1):
        y = sigma(z)
        d1, d2 = deriv(y, z)
        ys.append(y), d1s.append(d1), d2s.append(d2)
        z = torch.nn.functional.linear(y, W[l], b[l])
    us, ps = [None] * n_hidden, [None] * n_hidden
    us[-1] = d1s[-1] * W[-1]
    for l in range(n_hidden - 2, -1, -1):
        ps[l] = us[l + 1] @ W[l + 1]
        us[l] = ps[l] * d1s[l]
    grad = (W[0].t() @ us[0].t()).t()
    return z, grad, [*ys, *d1s, *d2s, *us, *ps[:-1]]


class _ReverseGradient(torch.autograd.Function):
    """(ψ(x), ∇ψ(x)) of a one-output MLP by a reverse sweep, differentiable once in x and the weights.

    ``apply(x, sigma, deriv, W_1, b_1, …, W_L, b_L)`` → value (B, 1), gradient (B, d). Forward, with
    z_l the pre-activations, y_l = σ(z_l) and d_l = σ'(z_l) of the H hidden layers:

        u_H = d_H ⊙ w_out,   p_l = u_{l+1} W_{l+1},   u_l = p_l ⊙ d_l,   ∇ψ = u_1 W_1

    Backward (the sweep's vector–Jacobian product, written out): from ḡ = ∂ℓ/∂∇ψ,
    ū_1 = ḡ W_1ᵀ, W̄_1 = u_1ᵀ ḡ; then down the sweep d̄_l = ū_l ⊙ p_l, p̄_l = ū_l ⊙ d_l,
    W̄_{l+1} += u_{l+1}ᵀ p̄_l, ū_{l+1} = p̄_l W_{l+1}ᵀ (w̄_out = Σ_B p̄_H); then back up the network
    z̄_l = ȳ_l ⊙ d_l + d̄_l ⊙ σ''(z_l), W̄_l += z̄_lᵀ y_{l−1}, b̄_l = Σ_B z̄_l, ȳ_{l−1} = z̄_l W_l,
    with ȳ_H = v̄ w_out from the value's adjoint v̄ and x̄ = z̄_1 W_1. Products with the d-wide
    operands are laid out d-major (faster on CPU BLAS than the textbook order).
    """

    @staticmethod
    def forward(ctx, x, sigma, deriv, *params):
        value, grad, saved = _reverse_sweep(x, sigma, deriv, params)
        ctx.n_hidden = len(params) // 2 - 1
        ctx.set_materialize_grads(False)
        ctx.save_for_backward(x, *params, *saved)
        return value, grad

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, value_bar, grad_bar):
        H = ctx.n_hidden
        saved = ctx.saved_tensors
        x, params = saved[0], saved[1 : 2 * H + 3]
        ys, d1s, d2s, us = (saved[2 * H + 3 + k * H : 2 * H + 3 + (k + 1) * H] for k in range(4))
        W = params[0::2]
        ps = list(saved[6 * H + 3 :]) + [W[-1]]
        gW: list = [None] * (H + 1)
        gb: list = [None] * (H + 1)
        dbar: list = [None] * H
        if grad_bar is not None:
            gW[0] = (grad_bar.t() @ us[0]).t()
            ubar = torch.nn.functional.linear(grad_bar, W[0])
            for l in range(H):
                dbar[l] = ubar * ps[l]
                pbar = ubar * d1s[l]
                if l < H - 1:
                    gW[l + 1] = us[l + 1].t() @ pbar
                    ubar = torch.nn.functional.linear(pbar, W[l + 1])
                else:
                    gW[H] = pbar.sum(0, keepdim=True)
        ybar = None
        if value_bar is not None:
            gvW = (value_bar.t() @ ys[-1])
            gW[H] = gvW if gW[H] is None else gW[H] + gvW
            gb[H] = value_bar.sum(0)
            ybar = value_bar * W[-1]
        xbar = None
        for l in range(H - 1, -1, -1):
            zbar = None if ybar is None else ybar * d1s[l]
            if dbar[l] is not None:
                zbar = dbar[l] * d2s[l] if zbar is None else zbar + dbar[l] * d2s[l]
            if zbar is None:
                break
            gb[l] = zbar.sum(0)
            inp = ys[l - 1] if l > 0 else x
            gz = zbar.t() @ inp if l > 0 else (inp.t() @ zbar).t()
            gW[l] = gz if gW[l] is None else gW[l] + gz
            if l > 0:
                ybar = zbar @ W[l]
            elif ctx.needs_input_grad[0]:
                xbar = (W[0].t() @ zbar.t()).t()
        grads = [xbar, None, None]
        for gw, gbias in zip(gW, gb):
            grads += [gw, gbias]
        return tuple(grads)


class PsiMLP(Embedding):
    """ψ: R^d → R^n, an MLP d → w_1 → … → w_L → n with a smooth activation.

    Parameters
    ----------
    dim : int
        Input dimension d.
    hidden : sequence of int
        Widths of the hidden layers (the paper's code: (64, 64); its text: (32, 32)).
    activation : str
        One of :data:`ACTIVATIONS` (default ``"tanh"``).
    n_out : int
        Number of graph components n (default 1).
    init : {"default", "near_zero"}
        PyTorch's default initialisation, or default hidden layers with an output layer of
        standard deviation ``near_zero_scale`` and zero bias (ψ ≈ 0: the manifold starts flat).
    """

    def __init__(
        self,
        dim: int,
        hidden: tuple[int, ...] | list[int] = (64, 64),
        activation: str = "tanh",
        n_out: int = 1,
        init: str = "default",
        near_zero_scale: float = 1e-3,
    ):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose one of {sorted(ACTIVATIONS)}")
        if init not in ("default", "near_zero"):
            raise ValueError(f"unknown init {init!r}; choose 'default' or 'near_zero'")
        self.dim, self.n_out = dim, n_out
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        widths = (dim, *self.hidden, n_out)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        if init == "near_zero":
            with torch.no_grad():
                self.layers[-1].weight.normal_(0.0, near_zero_scale)
                self.layers[-1].bias.zero_()
        self._sigma, self._deriv = ACTIVATIONS[activation]

    def rescale(self, factor: float) -> None:
        """In place, ψ(x) ← ψ(c x)/c with c = ``factor`` > 0: the graph scaled by c in every
        coordinate. ∇ψ(x) becomes ∇ψ(c x), so G(x) ← G(c x), and a manifold DS trained on
        positions c·x, velocities c·ẋ (and accelerations) is, with this ψ and the same K and D,
        the same DS in x: ẋ = f(c x)/c, ẍ = f(c x, c ẋ)/c (docs/design.md §4.2)."""
        c = float(factor)
        if not c > 0:
            raise ValueError(f"the rescaling factor must be positive, got {factor}")
        with torch.no_grad():
            self.layers[0].weight.mul_(c)
            self.layers[-1].weight.div_(c)
            self.layers[-1].bias.div_(c)

    def forward(self, x: Tensor) -> Tensor:
        h = x
        for layer in self.layers[:-1]:
            h = self._sigma(layer(h))
        return self.layers[-1](h)

    def jet(self, x: Tensor, v: Tensor | None = None) -> Jet:
        if v is None and self.n_out == 1 and len(self.layers) > 1:
            params = [p for layer in self.layers for p in (layer.weight, layer.bias)]
            if torch.is_grad_enabled() and (x.requires_grad or any(p.requires_grad for p in params)):
                value, grad = _ReverseGradient.apply(x, self._sigma, self._deriv, *params)
            else:  # inference: the same sweep without a graph (and traceable by the exporters)
                value, grad, _ = _reverse_sweep(x, self._sigma, self._deriv, params)
            return Jet(value, grad.unsqueeze(1))
        d, b = self.dim, x.shape[0]
        first = self.layers[0]
        z = first(x)  # (B, w)
        # value z (B, w), Jacobian columns jz = ∂z/∂x_i (d, B, w), and along v the first (t = ∂z v)
        # and second (s) directional derivatives (B, w)
        jz = first.weight.t().unsqueeze(1).expand(d, b, first.weight.shape[0])
        tz = None if v is None else v @ first.weight.t()
        sz = None
        for layer in self.layers[1:]:
            y = self._sigma(z)
            d1, d2 = self._deriv(y, z)
            w = layer.weight
            if v is not None:
                sh = d2 * tz * tz if sz is None else d1 * sz + d2 * tz * tz
                tz, sz = torch.nn.functional.linear(d1 * tz, w), torch.nn.functional.linear(sh, w)
            jz = torch.matmul(d1 * jz, w.t())
            z = torch.nn.functional.linear(y, w, layer.bias)
        grad = jz.permute(1, 2, 0)  # (B, n, d)
        if v is not None and sz is None:  # no hidden layer: ψ is affine
            sz = torch.zeros_like(z)
        return Jet(z, grad, sz)

    def extra_repr(self) -> str:
        return f"dim={self.dim}, hidden={self.hidden}, activation={self.activation!r}, n_out={self.n_out}"


