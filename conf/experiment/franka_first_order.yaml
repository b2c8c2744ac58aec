# @package _global_
# First-order 3-D DS for the simulated Franka (geods simulate controller=operational_space|qp_ik).
#   geods train experiment=franka_first_order [seed=N]
# The paper's model and optimiser (psi 3->64->64->1 tanh, full learned K, Adam 1e-2, weight decay
# 1e-6, plateau halving, 5000 iterations) on franka_demos, which training retimes (data.timing=auto:
# the recordings pause; docs/design.md §4.1), split as the authors' robot experiment: train demos
# 1-4, test demos 5-7 (the permutation of split seed 228).
defaults:
  - override /model: first_order
  - override /train: paper

dataset: franka_demos
data:
  split_seed: 228          # permutation [0 1 2 3 4 5 6]: train demo_1..4, test demo_5..7
model:
  psi:
    hidden: [64, 64]
  stiffness:
    structure: full
train:
  threads: 1
name: franka1
