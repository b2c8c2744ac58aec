# PROFILE=quick twin of evaluation.yaml: two rows, two repetitions, tiny models and budgets.
name: evaluation_quick
description: "smoke run of the evaluation protocol (not comparable with the paper)"
rows:
  a: [dataset=arm2_demo1]
  b: [dataset=arm2_demo2]
methods:
  euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
  first_order: [model=first_order, "model.psi.hidden=[16,16]"]
  second_order: [model=second_order, "model.psi.hidden=[16,16]"]
  second_order_euclidean: [model=second_order, model.damping_mode=euclidean, "model.psi.hidden=[16,16]"]
reps: 2
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100, train.threads=1]
evaluate: true
eval_dt: 0.02
eval_horizon: 10.0
test_mse: false
stability:
  enabled: false
recovery:
  retries: 1
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
