"""Evaluation of a trained manifold DS in numpy: single states for control loops, batches for
grid rollouts.

A control tick queries the DS at one state; torch's per-call overhead dominates there.
:class:`NumpyDS` copies ψ's weights into float64 numpy arrays and evaluates the same closed forms
(docs/design.md §1) with a handful of small matrix-vector products:

    ẋ = −G⁻¹K(x − x*),    ẍ = −G⁻¹(K(x − x*) + Dẋ + g (ẋᵀHẋ))   (n = 1, Sherman–Morrison)

:meth:`NumpyDS.batch` evaluates them for a (B, d) batch (∇ψ by one reverse sweep, ẋᵀHẋ by the
forward directional pass; a single state is a batch of one). :class:`NumpyDS` also carries the
metric, stiffness and potential (the manifold protocol on arrays), so the deployed terms, written
once for both backends (:mod:`geods_cli.dynamics.arrays`), take it as their base. :func:`batched`
turns it to face torch (:class:`TorchFacing`) for :func:`~geods_cli.dynamics.integrate.rollout`
(the grid stability check of the tables; the deployed forms around it:
:func:`geods_cli.dynamics.deployed.numpy_twin`).

Manifold systems: only :class:`~geods_cli.geometry.mlp.PsiMLP` embeddings with one graph component
are supported. :class:`NumpyFlow` does the same for the Euclideanizing Flows baseline;
``tests/dynamics/test_fast.py`` proves equality with the torch model (1e-6 in float32, 1e-10 in
float64).
"""

from __future__ import annotations

import numpy as np

from geods_cli.dynamics.systems import Field, FirstOrderDS, ManifoldField, SecondOrderDS

_ACT = {
    "tanh": lambda z: (lambda y: (y, 1.0 - y * y, -2.0 * y * (1.0 - y * y)))(np.tanh(z)),
    "softplus": lambda z: (np.logaddexp(0.0, z), 1.0 / (1.0 + np.exp(-z)), (lambda s: s * (1 - s))(1.0 / (1.0 + np.exp(-z)))),
    "sigmoid": lambda z: (lambda y: (y, y * (1 - y), y * (1 - y) * (1 - 2 * y)))(1.0 / (1.0 + np.exp(-z))),
    "sin": lambda z: (np.sin(z), np.cos(z), -np.sin(z)),
}


class NumpyDS(ManifoldField):
    """A first- or second-order manifold DS in numpy, at one state (1-D arrays of length d) or a
    batch ((B, d) arrays) alike, with its metric, stiffness and potential (the
    :class:`~geods_cli.dynamics.systems.ManifoldField` protocol on arrays), so that the deployed
    terms of :mod:`geods_cli.dynamics.deployed` take it as their base.

    Build with :meth:`from_model`; call ``ds(x)`` (order 1) or ``ds(x, v)`` (order 2).
    """

    def __init__(self, weights, biases, activation, K, D, attractor, order, damping_mode="riemannian", kernels=None):
        self.W = [np.ascontiguousarray(w, dtype=np.float64) for w in weights]
        self.b = [np.asarray(b, dtype=np.float64) for b in biases]
        self.act = _ACT[activation]
        self.K = np.asarray(K, dtype=np.float64)
        self.D = None if D is None else np.asarray(D, dtype=np.float64)
        self.attractor = np.asarray(attractor, dtype=np.float64)
        self.order = int(order)
        self.damping_mode = damping_mode
        self.dim = self.attractor.shape[0]
        #: Gaussian deformations ψ̂ = ψ + Σ η_i exp(−|x − c_i|²/(2σ_i²)) (the direct obstacle method)
        self.kernels = [] if kernels is None else [(np.asarray(c, float), float(s), float(w)) for c, s, w in kernels]
        self._memo = None  # (x, ψ, ∇ψ) of the last batch: a deployed term asks for ∇ψ at one x several times

    def with_kernels(self, kernels) -> "NumpyDS":
        """A copy deformed by Gaussian kernels ``[(centre (d,), sigma, weight), ...]``."""
        out = NumpyDS.__new__(NumpyDS)
        out.__dict__.update(self.__dict__)
        out.kernels = self.kernels + [(np.asarray(c, float), float(s), float(w)) for c, s, w in kernels]
        out._memo = None
        return out

    @classmethod
    def from_model(cls, model) -> "NumpyDS":
        from geods_cli.geometry.mlp import PsiMLP

        if not isinstance(model, (FirstOrderDS, SecondOrderDS)) or not isinstance(model.embedding, PsiMLP) \
                or model.embedding.n_out != 1:
            raise TypeError("NumpyDS supports first- and second-order manifold systems with a one-component PsiMLP "
                            "embedding")
        emb, second = model.embedding, isinstance(model, SecondOrderDS)
        det = lambda t: t.detach().cpu().double().numpy()  # noqa: E731
        return cls(
            [det(l.weight) for l in emb.layers], [det(l.bias) for l in emb.layers], emb.activation,
            det(model.stiffness()), det(model.damping()) if second else None, det(model.attractor), model.order,
            model.damping_mode if second else "riemannian",
        )

    def jet(self, x: np.ndarray, v: np.ndarray | None = None):
        """ψ(x), ∇ψ(x) (d,), and vᵀHv (or None) at one state (:meth:`jet_batch` of a batch of one)."""
        x = np.asarray(x, dtype=np.float64)[None]
        psi, g, hvv = self.jet_batch(x, None if v is None else np.asarray(v, dtype=np.float64)[None])
        return psi[0], g[0], (None if hvv is None else hvv[0])

    def __call__(self, x: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """ẋ (order 1) or ẍ (order 2) at one state (1-D arrays of length d) or a batch ((B, d))."""
        x = np.asarray(x, dtype=np.float64)
        v = None if v is None else np.asarray(v, dtype=np.float64)
        if x.ndim == 1:
            return self.batch(x[None], None if v is None else v[None])[0]
        return self.batch(x, v)

    # ------------------------------------------------------------------ the manifold protocol

    def stiffness(self) -> np.ndarray:
        """K, (d, d)."""
        return self.K

    def _grad(self, x: np.ndarray) -> np.ndarray:
        """∇ψ at x, (d,) for a state or (B, d) for a batch."""
        x = np.asarray(x, dtype=np.float64)
        g = self.jet_batch(np.atleast_2d(x))[1]
        return g[0] if x.ndim == 1 else g

    def metric(self, x: np.ndarray) -> np.ndarray:
        """G(x) = I + ∇ψ∇ψᵀ, (..., d, d)."""
        g = self._grad(x)
        return np.eye(g.shape[-1]) + g[..., :, None] * g[..., None, :]

    def solve_metric(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """G(x)⁻¹w = w − ∇ψ (∇ψ·w)/(1 + |∇ψ|²) (Sherman–Morrison)."""
        g = self._grad(x)
        return w - g * ((g * w).sum(-1, keepdims=True) / (1.0 + (g * g).sum(-1, keepdims=True)))

    def metric_norm(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """|v|_G(x) = sqrt(|v|² + (∇ψ·v)²); v (..., d) → (..., 1)."""
        g = self._grad(x)
        return np.sqrt((v * v).sum(-1) + (g * v).sum(-1) ** 2)[..., None]

    def metric_inner(self, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """⟨u, w⟩_G(x) = u·w + (∇ψ·u)(∇ψ·w); u, w (..., d) → (..., 1)."""
        g = self._grad(x)
        return ((u * w).sum(-1) + (g * u).sum(-1) * (g * w).sum(-1))[..., None]

    def potential(self, x: np.ndarray) -> np.ndarray:
        """φ = ½(x − x*)ᵀK(x − x*), shape x.shape[:-1]."""
        e = np.asarray(x, dtype=np.float64) - self.attractor
        return 0.5 * ((e @ self.K) * e).sum(-1)

    def energy(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """V = ½|v|²_G(x) + φ(x), shape x.shape[:-1]."""
        return 0.5 * self.metric_norm(x, v)[..., 0] ** 2 + self.potential(x)

    # ------------------------------------------------------------------ batches of states

    def jet_batch(self, x: np.ndarray, v: np.ndarray | None = None):
        """:meth:`jet` for a batch: ψ (B,), ∇ψ (B, d) and vᵀHv (B,) (or None) at x (B, d).

        ∇ψ by one reverse sweep (a (B, w) matrix product per layer), vᵀHv by the forward
        directional pass of :meth:`jet`; no per-sample Jacobians. ψ and ∇ψ of the last batch are
        kept (read-only): asked again at equal x without v, they are not recomputed."""
        memo = self._memo
        if v is None and memo is not None and memo[0].shape == x.shape and np.array_equal(memo[0], x):
            return memo[1], memo[2], None
        W, b = self.W, self.b
        z = x @ W[0].T + b[0]  # (B, w)
        t = None if v is None else v @ W[0].T
        s = None if v is None else np.zeros_like(z)
        slopes = []
        for Wl, bl in zip(W[1:], b[1:]):
            y, d1, d2 = self.act(z)
            slopes.append(d1)
            if v is not None:
                s = (d1 * s + d2 * t * t) @ Wl.T
                t = (d1 * t) @ Wl.T
            z = y @ Wl.T + bl
        up = np.broadcast_to(W[-1][0], slopes[-1].shape) if slopes else None
        for l in range(len(slopes) - 1, -1, -1):  # reverse sweep: ∂ψ/∂y_l -> ∂ψ/∂y_{l-1}
            up = (up * slopes[l]) @ W[l]
        g = up if slopes else np.broadcast_to(W[0][0], x.shape).copy()
        psi, hvv = z[:, 0], (None if v is None else s[:, 0])
        for c, sig, w in self.kernels:
            e = x - c
            k = w * np.exp(-(e * e).sum(-1) / (2.0 * sig * sig))
            psi, g = psi + k, g - k[:, None] * e / (sig * sig)
            if v is not None:
                hvv = hvv + k * (((v * e).sum(-1)) ** 2 / sig**4 - (v * v).sum(-1) / (sig * sig))
        psi.flags.writeable = g.flags.writeable = False  # fresh arrays (ψ a view of the last layer's)
        self._memo = (np.array(x), psi, g)
        return psi, g, hvv

    def batch(self, x: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """ẋ (order 1) or ẍ (order 2) at a batch of states x, v of shape (B, d)."""
        x = np.asarray(x, dtype=np.float64)
        e = x - self.attractor
        if self.order == 1:
            _, g, _ = self.jet_batch(x)
            w = e @ self.K.T
        else:
            v = np.asarray(v, dtype=np.float64)
            _, g, hvv = self.jet_batch(x, v if v.any() else None)  # at rest vᵀHv = 0 (and ∇ψ maybe kept)
            hvv = np.zeros(len(x)) if hvv is None else hvv
            w = e @ self.K.T + g * hvv[:, None]
            if self.damping_mode == "riemannian":
                w = w + v @ self.D.T
        out = -(w - g * ((g * w).sum(-1) / (1.0 + (g * g).sum(-1)))[:, None])
        if self.order == 2 and self.damping_mode != "riemannian":
            out = out - v @ self.D.T
        return out


class NumpyFlow(Field):
    r"""A Euclideanizing Flow (:class:`~geods_cli.dynamics.flows.EuclideanizingFlow`) evaluated in
    numpy on (B, d) batches: the same closed forms (coupling chain forward with each layer's
    :math:`C` and :math:`e^{s}`, then the inverse-Jacobian solves in reverse order), with
    :math:`\Phi(x^*)` computed once instead of at every query. The (B, F) Fourier features go
    through torch (its vectorised cos and sin are faster than numpy's: ``make bench``); the small
    products, the squashing and the solves are numpy (less overhead per op than torch).
    ``tests/dynamics/test_fast.py`` proves equality with the torch model (1e-10 in float64).
    """

    order = 1

    def __init__(self, layers, offset, scale, attractor, variant="paper", speed=1.0, latent_eps=1e-3):
        self.layers = layers  # dicts: a, b (index arrays), W (F, n_a), beta (F,), L (2 n_b, F), c, K, s_max
        self.offset = np.asarray(offset, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        self.attractor = np.asarray(attractor, dtype=np.float64)
        self.dim = self.attractor.shape[0]
        self.variant, self.speed, self.latent_eps = variant, float(speed), float(latent_eps)
        self.y_star = self.transform(self.attractor[None])

    @classmethod
    def from_model(cls, flow) -> "NumpyFlow":
        import torch

        det = lambda t: t.detach().cpu().double().numpy()  # noqa: E731
        layers = []
        for layer in flow.layers:
            net = layer.net
            W, L = det(net.weight), det(net.output.weight) * net.amplitude
            n_b, n_a = layer.n_b, W.shape[1]
            # K[(o, i), f] = −√(2/F) L_of W_fi: ∂r/∂x_a = sin z Kᵀ, reshaped (B, 2 n_b, n_a)
            K = -(L[:, None, :] * W.T[None, :, :]).reshape(2 * n_b * n_a, -1)
            beta = det(net.phase)
            layers.append(dict(a=det(layer.a_idx).astype(int), b=det(layer.b_idx).astype(int), W=W, beta=beta,
                               L=L, c=det(net.output.bias), K=K, s_max=layer.s_max, n_b=n_b, n_a=n_a,
                               WT_t=torch.from_numpy(np.ascontiguousarray(W.T)), beta_t=torch.from_numpy(beta)))
        return cls(layers, det(flow.offset), det(flow.scale), det(flow.attractor), flow.variant,
                   float(flow.speed.detach()), flow.latent_eps)

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Φ(x), (B, d) → (B, d)."""
        y = (np.asarray(x, dtype=np.float64) - self.offset) * self.scale
        for l in self.layers:
            out = np.cos(y[:, l["a"]] @ l["W"].T + l["beta"]) @ l["L"].T + l["c"]
            s = l["s_max"] * np.tanh(out[:, : l["n_b"]] / l["s_max"])
            y = y.copy()
            y[:, l["b"]] = y[:, l["b"]] * np.exp(s) + out[:, l["n_b"]:]
        return y

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """ẋ at one state (d,) or a batch (B, d)."""
        x = np.asarray(x, dtype=np.float64)
        return self.batch(x[None])[0] if x.ndim == 1 else self.batch(x)

    def batch(self, x: np.ndarray) -> np.ndarray:
        """ẋ = −J_Φ(x)⁻¹ ∇V(Φ(x)) (or Rana's normalised field) at a batch x (B, d)."""
        import torch

        y = (np.asarray(x, dtype=np.float64) - self.offset) * self.scale
        B, states = y.shape[0], []
        for l in self.layers:
            a, b, nb = l["a"], l["b"], l["n_b"]
            z = torch.addmm(l["beta_t"], torch.from_numpy(y[:, a]), l["WT_t"])  # (B, F)
            out = torch.cos(z).numpy() @ l["L"].T + l["c"]  # torch's vectorised cos/sin: faster than numpy's
            dr = (torch.sin(z).numpy() @ l["K"].T).reshape(B, 2 * nb, l["n_a"])
            th = np.tanh(out[:, :nb] / l["s_max"])
            exp_s = np.exp(l["s_max"] * th)
            xb_e = y[:, b] * exp_s
            states.append(((xb_e * (1.0 - th * th))[:, :, None] * dr[:, :nb] + dr[:, nb:], exp_s))
            y = y.copy()
            y[:, b] = xb_e + out[:, nb:]
        v = y - self.y_star
        if self.variant == "paper":
            v = -v
        else:
            v = -self.speed * v / np.sqrt((v * v).sum(-1, keepdims=True) + self.latent_eps**2)
        for l, (coupling, exp_s) in zip(reversed(self.layers), reversed(states)):
            v = v.copy()
            v[:, l["b"]] = (v[:, l["b"]] - np.einsum("nij,nj->ni", coupling, v[:, l["a"]])) / exp_s
        return v / self.scale


class TorchFacing(Field):
    """A numpy field (:class:`NumpyFlow`, or :class:`NumpyDS` through :class:`TorchFacingManifold`)
    on (B, d) float64 tensors, for :func:`~geods_cli.dynamics.integrate.rollout` and the torch
    faces of the deployed terms: each call converts its tensors to arrays and back, nothing else."""

    def __init__(self, field):
        import torch

        self.field, self.order, self.dim = field, field.order, field.dim
        self.attractor = torch.as_tensor(field.attractor, dtype=torch.float64)

    @staticmethod
    def _out(a):
        import torch

        return torch.from_numpy(np.asarray(a, dtype=np.float64))

    @staticmethod
    def _in(t):
        return None if t is None else t.detach().cpu().numpy()

    def __call__(self, x, v=None):
        return self._out(self.field(self._in(x)) if v is None else self.field(self._in(x), self._in(v)))


class TorchFacingManifold(TorchFacing, ManifoldField):
    """:class:`TorchFacing` of a :class:`NumpyDS`, with its metric, stiffness and potential."""

    def stiffness(self):
        """K as a (d, d) float64 tensor."""
        return self._out(self.field.K)

    def metric(self, x):
        return self._out(self.field.metric(self._in(x)))

    def solve_metric(self, x, w):
        return self._out(self.field.solve_metric(self._in(x), self._in(w)))

    def metric_norm(self, x, v):
        return self._out(self.field.metric_norm(self._in(x), self._in(v)))

    def metric_inner(self, x, u, w):
        return self._out(self.field.metric_inner(self._in(x), self._in(u), self._in(w)))

    def potential(self, x):
        return self._out(self.field.potential(self._in(x)))

    def energy(self, x, v):
        return self._out(self.field.energy(self._in(x), self._in(v)))


def numpy_face(model):
    """The numpy closed forms of a trained ``model`` on arrays, or None: its :class:`NumpyFlow` (a
    Euclideanizing Flow) or its :class:`NumpyDS` (a plain first- or second-order manifold DS with a
    one-component PsiMLP)."""
    from geods_cli.dynamics.flows import EuclideanizingFlow

    if type(model) is EuclideanizingFlow:
        return NumpyFlow.from_model(model)
    if type(model) not in (FirstOrderDS, SecondOrderDS):
        return None
    try:
        return NumpyDS.from_model(model)
    except TypeError:
        return None


def batched_manifold(model) -> TorchFacingManifold | None:
    """A plain first- or second-order manifold DS (exactly a FirstOrderDS or SecondOrderDS) with a
    one-component PsiMLP as its :class:`NumpyDS` facing torch, else None."""
    face = numpy_face(model)
    return TorchFacingManifold(face) if isinstance(face, NumpyDS) else None


def batched(model):
    """The numpy batch path of a trained ``model`` when it has one, else None: a Euclideanizing Flow
    becomes its :class:`NumpyFlow`, a plain manifold DS its :class:`NumpyDS` (:func:`batched_manifold`),
    each facing torch (:class:`TorchFacing`). The deployed forms of these have theirs too
    (:func:`geods_cli.dynamics.deployed.numpy_twin`)."""
    face = numpy_face(model)
    if face is None:
        return None
    return TorchFacingManifold(face) if isinstance(face, NumpyDS) else TorchFacing(face)
