# The paper's "Evaluation results" table (docs/design.md §4): six two-link-arm sets (rows a-f), five
# repetitions each a fresh random 4/3 split of the 7 demonstrations (seed = split seed = rep),
# EF vs first vs second order, RMSE / CS / DTWD under both conventions. The same runs give the
# "Training results" table (final loss, seconds per epoch, epochs).
# Every cell is `geods train <common> <row> <method> seed=<rep>` + `geods evaluate`.
defaults:
  - _self_
  - rows@rows: arm2          # protocols/rows/arm2.yaml: rows a-f = arm2_demo1..6 (a group, so that an overlay can
                             # replace the whole set: merging a mapping only adds keys)

name: evaluation
description: "Evaluation results (paper Table): rows a-f = arm2_demo1..6, 5 random 4/3 splits"
rows: {}                     # from the defaults list above (protocols/rows/arm2.yaml)
methods:
  euclideanizing_flow: [model=euclideanizing_flow]   # 10 layers x 200 features, lengthscale 1.5
  # psi 2x64 tanh starting flat (the paper's text's near-zero init: output layer std 1e-3); the authors' code uses
  # PyTorch's default (model.psi.init=default). Why the protocol starts flat: docs/findings.md §3
  first_order: [model=first_order, model.psi.init=near_zero]            # K full SPD learned
  second_order: [model=second_order, model.psi.init=near_zero]          # K and D full SPD learned (Theorem-1 damping G^-1 D xdot)
  second_order_euclidean: [model=second_order, model.damping_mode=euclidean, model.psi.init=near_zero]   # the authors' code: D xdot
reps: 5
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [train=paper, train.threads=1, train.compile=true]   # Adam 1e-2, wd 1e-6, plateau 0.5/200, <= 5000 epochs,
                          # tol 1e-10; compiled (equal to eager within float32 rounding, the 5000 iterations repay it)
evaluate: true
eval_dt: 0.01              # DTWD rollout step (authors: 20 s at dt 0.01 from rest)
eval_horizon: 20.0
test_mse: false
stability:
  enabled: false
recovery:                  # on divergence (NaN, loss x1e6, final loss above the initial one or 10 x the run's lowest)
  retries: 2               # restart with lr x 0.5^k and gradient norm clipped at 1.0
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
