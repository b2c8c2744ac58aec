# Damped oscillator on the graph of psi, run in learned coordinates y = Phi(x) (geods_cli/dynamics/latent.py):
#   yddot = -G_psi(y)^-1 (K y + D ydot) - Xi ydot,  ydot = J_Phi xdot,
#   xddot = J_Phi^-1 (yddot - Jdot_Phi xdot),  Phi(x) = phi(x) - phi(x*).
# V = 1/2 ydot^T G_psi ydot + 1/2 y^T K y, Vdot = -ydot^T D ydot <= 0 (riemannian damping).
kind: latent_second_order
n_layers: 4
n_features: 64
lengthscale: 1.5
psi:
  hidden: [64, 64]
  activation: tanh
  init: near_zero
  n_out: 1                # components of psi: R^d -> R^n (n > 1: a wider embedding, G = I + J^T J)
stiffness:
  structure: full
  init: 1.0
  init_mode: fixed
  learnable: true
damping:
  structure: full
  init: null               # null: D = 2 sqrt(K), critically damped in flat y
  init_mode: fixed
  learnable: true
damping_mode: riemannian   # riemannian: inside G^-1 (Vdot = -ydot^T D ydot) | euclidean
