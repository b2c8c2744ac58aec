# The paper's appendix ablation: second-order MSE over psi's depth (1-6 hidden layers) x width
# (8-256), with K and D spherical and fixed (D critically damped in flat space: D = 2 sqrt(K)).
# The paper does not name the dataset; row a (arm2_demo1) is used here. It trains to convergence
# with 1000 points per demonstration and averages 10 runs; the default here is a smaller budget
# (3 repetitions, 1000 epochs, 250 points per demonstration). For the paper's
# budget: ablation.reps=10 and drop the data.n_points / train.max_epochs overrides from `common`.
name: ablation
description: "Ablation (paper appendix): second order, K and D spherical and fixed, layers x width"
grid:
  layers: [1, 2, 3, 4, 5, 6]
  widths: [8, 16, 32, 64, 128, 256]
methods:
  second_order: [model=second_order, model.stiffness.structure=spherical, model.stiffness.learnable=false,
                 model.damping.structure=spherical, model.damping.learnable=false]
reps: 3
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [dataset=arm2_demo1, train=paper, train.max_epochs=1000, data.n_points=250, train.threads=1]
evaluate: false            # the appendix reports MSE only
test_mse: true             # MSE of the predicted accelerations on the 3 test demonstrations
stability:
  enabled: false
recovery:
  retries: 2
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
