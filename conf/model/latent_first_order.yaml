# Gradient flow on the graph of psi, run in learned coordinates y = Phi(x) (geods_cli/dynamics/latent.py):
#   ydot = -G_psi(y)^-1 K y,  xdot = J_Phi(x)^-1 ydot,  Phi(x) = phi(x) - phi(x*),
# phi a chain of the Euclideanizing Flow's affine coupling layers (identity at the start).
# V = 1/2 Phi(x)^T K Phi(x) decreases along every motion; x* is the only equilibrium.
kind: latent_first_order
n_layers: 4                # coupling layers of Phi
n_features: 64             # random Fourier features per layer
lengthscale: 1.5           # of the features, in training units
psi:
  hidden: [64, 64]
  activation: tanh
  init: near_zero          # psi ~ 0: the start is xdot = -K (x - x*)
  n_out: 1                # components of psi: R^d -> R^n (n > 1: a wider embedding, G = I + J^T J)
stiffness:
  structure: full
  init: 1.0
  init_mode: fixed
  learnable: true
