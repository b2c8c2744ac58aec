# PROFILE=quick overlay of lasa.yaml: two shapes, one seed, tiny budgets, a coarse stability grid.
defaults:
  - lasa
  - _self_

name: lasa_quick
description: "smoke run of the LASA benchmark"
lasa:
  shapes: [Angle, Sshape]
methods:
  euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
  first_order: [model=first_order, "model.psi.hidden=[16,16]"]
  second_order: [model=second_order, "model.psi.hidden=[16,16]", data.settle_tail=0.05]
reps: 1
common: [train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100, train.threads=1]
eval_dt: 0.02
eval_horizon: 10.0
stability:
  grid: 4
  horizon: 20.0
  dt: 0.02
recovery:
  retries: 1
speed_floor:
  floor: 0.1
followup:
  horizon: 60.0
  methods: []
refine:
  dt: 0.005
