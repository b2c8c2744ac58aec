# PROFILE=quick twin of ablation.yaml: a 2 x 2 corner of the grid, one repetition, tiny budget.
name: ablation_quick
description: "smoke run of the ablation (not comparable with the paper)"
grid:
  layers: [1, 2]
  widths: [8, 16]
methods:
  second_order: [model=second_order, model.stiffness.structure=spherical, model.stiffness.learnable=false,
                 model.damping.structure=spherical, model.damping.learnable=false]
reps: 1
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [dataset=arm2_demo1, train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100,
         train.threads=1]
evaluate: false
test_mse: true
stability:
  enabled: false
recovery:
  retries: 1
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
