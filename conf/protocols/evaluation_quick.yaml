# PROFILE=quick overlay of evaluation.yaml: two rows, two repetitions, tiny models and budgets.
defaults:
  - evaluation
  - override rows@rows: arm2_quick   # rows a, b only
  - _self_

name: evaluation_quick
description: "smoke run of the evaluation protocol (not comparable with the paper)"
methods:
  euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
  first_order: [model=first_order, "model.psi.hidden=[16,16]"]
  second_order: [model=second_order, "model.psi.hidden=[16,16]"]
  second_order_euclidean: [model=second_order, model.damping_mode=euclidean, "model.psi.hidden=[16,16]"]
reps: 2
common: [train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100, train.threads=1]
eval_dt: 0.02
eval_horizon: 10.0
recovery:
  retries: 1
