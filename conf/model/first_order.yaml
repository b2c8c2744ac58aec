# Gradient flow on the learned manifold: xdot = -G^-1 K (x - x*)
kind: first_order
psi:
  hidden: [64, 64]         # the paper's stored results; its text says [32, 32]
  activation: tanh
  init: default            # default | near_zero
  n_out: 1                # components of psi: R^d -> R^n (n > 1: a wider embedding, G = I + J^T J)
stiffness:
  structure: full          # spherical | diagonal | full | eigen (log-eigenvalues + rotation)
  init: 1.0
  init_mode: fixed         # fixed: init * I | random: the authors' draw, eigenvalues init * e^u, u ~ U(0, 1)
  learnable: true
