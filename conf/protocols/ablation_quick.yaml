# PROFILE=quick overlay of ablation.yaml: a 2 x 2 corner of the grid, one repetition, tiny budget.
defaults:
  - ablation
  - _self_

name: ablation_quick
description: "smoke run of the ablation (not comparable with the paper)"
grid:
  layers: [1, 2]
  widths: [8, 16]
reps: 1
common: [dataset=arm2_demo1, train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100,
         train.threads=1]
recovery:
  retries: 1
