# The paper's optimiser, stopped when the loss no longer improves: the lowest loss improved by less
# than 5 % over the last 100 iterations (geods_cli.training.stalled), returning the lowest-loss iterate
# (keep_best: a stall-stopped run's last iterate can sit on one of Adam's loss spikes). A second order
# without init_from first fits the first-order flow on the same psi and K (warm_start): from scratch its
# loss stalls before its rollouts are right. Measurements behind these choices: docs/findings.md §7.
defaults:
  - paper
  - _self_
stall_window: 100
stall_improvement: 0.05
warm_start: true
keep_best: true
