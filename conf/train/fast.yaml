# The paper's optimiser, stopped when the loss no longer improves: the lowest loss improved by less
# than 5 % over the last 100 iterations (geods_cli.training.stalled). A second order without init_from
# first fits the first-order flow on the same psi and K (warm_start): from scratch its loss stalls
# before its rollouts are right. Measurements behind the window: docs/findings.md §7.
defaults:
  - paper
  - _self_
stall_window: 100
stall_improvement: 0.05
warm_start: true
