# @package _global_
# Second-order 3-D DS for the simulated Franka (geods simulate controller=qp_id), started from a
# first-order fit (the paper's incremental learning: psi and K copied, D critically damped):
#   geods train experiment=franka_second_order          fits the first order on the same psi and K
#                                                        first, in the same run (train.warm_start)
#   geods train experiment=franka_second_order init_from=<geods train experiment=franka_first_order run>
#                                                        the same model, bit for bit, from that run
# Same data and split as franka_first_order.yaml. On its own the second-order field fits the
# accelerations poorly (as the authors' robot model does); geods simulate steers it toward that
# first-order field (directional.weight=15, the authors' QP-ID setting; docs/results/robot.md).
defaults:
  - override /model: second_order
  - override /train: paper

dataset: franka_demos
data:
  split_seed: 228          # train demo_1..4, test demo_5..7 (the authors' robot split)
model:
  psi:
    hidden: [64, 64]
  stiffness:
    structure: full
  damping:
    structure: full
train:
  threads: 1
  warm_start: true
name: franka2
