# PROFILE=quick overlay of training.yaml (same models as evaluation_quick.yaml, few steps).
defaults:
  - training
  - _self_

methods:
  euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
  first_order: [model=first_order, "model.psi.hidden=[16,16]"]
  second_order: [model=second_order, "model.psi.hidden=[16,16]"]
common: [train=quick, data.n_points=100]
steps: 3
rounds: 2
warmup: 1
